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
    let res: Vec<f64> = [Diaphragm::Upward, Diaphragm::Downward]
        .into_iter()
        .flat_map(|d| CalibrationFigures::of(&p, d).to_array())
        .collect();
    let s: Vec<String> = res.iter().map(|v| format!("{v:.2}")).collect();
    println!("RES {}", s.join(" "));
    Ok(())
}
