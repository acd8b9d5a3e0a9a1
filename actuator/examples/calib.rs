//! Calibration helper: prints the calibrated metrics for a parameter file as one line
//! `RES up_with_ms up_without_ms up_save_eng up_save_dis down_with down_without down_save_eng
//! down_save_dis ...` (used by the calibration search described in the README).
use dct_actuator::experiments::*;
use dct_actuator::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let p = match std::env::args().nth(1) {
        Some(f) => ActuatorParams::from_toml_str(&std::fs::read_to_string(f)?)?,
        None => ActuatorParams::default(),
    };
    let mut res: Vec<f64> = Vec::new();
    for d in [Diaphragm::Upward, Diaphragm::Downward] {
        let a = step_response(&p, Variant::ForceAided, d);
        let b = step_response(&p, Variant::NoSpring, d);
        res.push(a.response_time_s.map_or(f64::NAN, |t| t * 1e3));
        res.push(b.response_time_s.map_or(f64::NAN, |t| t * 1e3));
        let w = engagement(&p, Variant::ForceAided, d);
        let wo = engagement(&p, Variant::NoSpring, d);
        res.push(torque_saving(&w, &wo, ENGAGE_WINDOW) * 100.0);
        res.push(torque_saving(&w, &wo, DISENGAGE_WINDOW) * 100.0);
        // the no-spring actuator must follow the force profile (hold 3000 N)
        let f = wo
            .iter()
            .find(|s| s.t >= 1.25)
            .map_or(0.0, |s| s.normal_force);
        res.push(f);
        res.push(b.time_at_limit_s * 1e3);
        let d1 = mean_abs_torque(&wo, PLATEAU_1000) - mean_abs_torque(&w, PLATEAU_1000);
        let d3 = mean_abs_torque(&wo, PLATEAU_3000) - mean_abs_torque(&w, PLATEAU_3000);
        res.push(d1 * 1e3);
        res.push(d3 * 1e3);
    }
    let s: Vec<String> = res.iter().map(|v| format!("{v:.2}")).collect();
    println!("RES {}", s.join(" "));
    Ok(())
}
