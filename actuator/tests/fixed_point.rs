//! `ActuatorWithController::step` skips the rest of a call's controller periods once one left
//! the actuator and its controller exactly where they were (a clutch held or open). The skip
//! must change nothing: stepped one period per call (1e-4 s, where nothing is ever skipped)
//! and ten per call (the plant's 1 ms), every output is the same, bit for bit, through a
//! close, a hold, a piston disturbance, an open and a rest at the open stop.

use dct_actuator::{ActuatorParams, ActuatorWithController, Command, Diaphragm, Variant};

#[test]
fn skipping_a_fixed_point_changes_no_bit_of_any_output() {
    let p = ActuatorParams::default();
    for (v, d) in [
        (Variant::ForceAided, Diaphragm::Upward),
        (Variant::ForceAided, Diaphragm::Downward),
        (Variant::NoSpring, Diaphragm::Upward),
        (Variant::ExistingProduction, Diaphragm::Upward),
    ] {
        let mut coarse = ActuatorWithController::new(p.clone(), v, d);
        let mut fine = coarse.clone();
        let period = p.controller.period_s;
        let per_ms = (1e-3 / period).round() as usize;
        for ms in 0..2000 {
            let cmd = match ms {
                0..=799 => Command::Force {
                    normal_force_n: 2500.0,
                },
                800..=1199 => Command::Force {
                    normal_force_n: 1200.0,
                },
                _ => Command::Open,
            };
            if ms == 600 {
                coarse.disturb_piston(150.0);
                fine.disturb_piston(150.0);
            }
            coarse.step(1e-3, &cmd);
            for _ in 0..per_ms {
                fine.step(period, &cmd);
            }
            assert_eq!(coarse.outputs(), fine.outputs(), "{v:?} {d:?} at {ms} ms");
            assert_eq!(
                coarse.controller().voltage_v.to_bits(),
                fine.controller().voltage_v.to_bits(),
                "{v:?} {d:?} at {ms} ms"
            );
        }
        // the drive did close, and did open again
        assert!(
            coarse.normal_force_n() < 50.0,
            "{v:?} {d:?}: {:.0} N at the end",
            coarse.normal_force_n()
        );
    }
}
