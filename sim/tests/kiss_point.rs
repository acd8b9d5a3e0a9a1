//! The kiss point: the vehicle profile's value (the TCU's calibration) against where
//! the paper plant's physics puts it, and a TCU tuned for the simple actuators that
//! only gets the profile's force-aided kiss point still shifts the paper plant
//! (two force-aided lever actuators, 4-DOF driveline) through every phase.
//! (The paper's shift with its own calibration: `paper_shift.rs`.)
use dct_actuator::Variant;
use dct_core::Frame;
use dct_dbc::{decode, Messages};
use embedded_can::Frame as _;
use std::time::Duration;

struct Run {
    shifts: Vec<dct_sim::analysis::Shift>,
    peak_power_w: [f64; 2],
}

fn run(variant: Variant, secs: f64) -> Run {
    let mut plant = dct_plant::force_aided::paper_plant(variant);
    let cal = dct_tcu::strategy::Calibration {
        kiss_angle_rad: profile_kiss(),
        ..Default::default()
    };
    let mut tcu = dct_tcu::Tcu::new(cal);
    let mut peak = [0.0f64; 2];
    let mut frames: Vec<(Duration, Frame)> = vec![];
    dct_sim::run_scenario(
        dct_sim::DriverScript::upshift(25.0),
        &mut tcu,
        &mut plant,
        Duration::from_secs_f64(secs),
        |t, f| frames.push((t, *f)),
    )
    .unwrap();
    for (_, f) in &frames {
        match decode(f.id(), f.data()) {
            Ok(Messages::Act1Status(a)) => {
                peak[0] = peak[0].max((12.0 * f64::from(a.act1_motor_current())).abs())
            }
            Ok(Messages::Act2Status(a)) => {
                peak[1] = peak[1].max((12.0 * f64::from(a.act2_motor_current())).abs())
            }
            _ => {}
        }
    }
    Run {
        shifts: dct_sim::analysis::shifts_of(&frames),
        peak_power_w: peak,
    }
}

/// The TCU's kiss point of the force-aided actuator, from the vehicle profile.
fn profile_kiss() -> f64 {
    dct_vehicle::Vehicle::builtin()
        .actuator(dct_vehicle::ActuatorKind::ForceAided)
        .kiss_angle_rad
}

/// Where the plant's physics puts the kiss point.
fn plant_kiss(variant: Variant) -> f64 {
    dct_plant::force_aided::ForceAidedActuator::new(
        Default::default(),
        variant,
        dct_actuator::Diaphragm::Upward,
    )
    .kiss_angle_rad()
}

#[test]
fn paper_plant_upshifts_through_all_four_phases() {
    let r = run(Variant::ForceAided, 14.0);
    eprintln!(
        "kiss {:.2} rad; shifts {:?}; peak |12 V x I| {:?}",
        plant_kiss(Variant::ForceAided),
        r.shifts,
        r.peak_power_w
    );
    let phases = |s: &dct_sim::analysis::Shift| -> Vec<String> {
        s.phases.iter().map(|p| p.name.clone()).collect()
    };
    assert!(
        r.shifts.iter().any(|s| (s.from_gear, s.to_gear) == (1, 2)
            && s.completed
            && s.gear_changed_at == s.end // 2nd reported with the return to Idle
            && phases(s) == ["Fill", "Torque", "Inertia", "End"]),
        "{:?}",
        r.shifts
    );
}

#[test]
fn the_profile_s_force_aided_kiss_point_is_the_actuator_s() {
    let model = plant_kiss(Variant::ForceAided);
    let tcu = profile_kiss();
    assert!(
        (model - tcu).abs() < 0.01,
        "actuator {model:.4} rad, TCU {tcu} rad"
    );
}
