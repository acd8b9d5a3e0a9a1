//! Prints the integrator convergence numbers (h = 100, 50, 25 us).
use dct_actuator::experiments::step_response;
use dct_actuator::{ActuatorParams, Diaphragm, Variant};

fn main() {
    for d in [Diaphragm::Upward, Diaphragm::Downward] {
        for v in [Variant::ForceAided, Variant::NoSpring] {
            let mut line = format!("{:<11} {:<8}", v.name(), d.name());
            for s in [1u32, 2, 4] {
                let mut p = ActuatorParams::default();
                p.integration.substeps_per_period = s;
                let r = step_response(&p, v, d);
                let t = r.response_time_s.map_or(f64::NAN, |t| t * 1e3);
                line += &format!(
                    " | h={:>3} us: {:.3} ms, {:.4} A",
                    100 / s,
                    t,
                    r.peak_current_a
                );
            }
            println!("{line}");
        }
    }
}
