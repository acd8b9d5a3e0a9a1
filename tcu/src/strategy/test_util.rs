//! Helpers shared by the strategy's unit tests.
use super::{Calibration, ClutchCmd, Gear, Inputs, Selector};
use std::time::Duration;

/// `v` milliseconds: the time unit the phase tests speak in.
pub(crate) fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

/// Rolling at `kmh` with 3rd and 4th engaged, engine at 2000 rpm, every input fresh.
pub(crate) fn rolling(selector: Selector, kmh: f64) -> Inputs {
    Inputs {
        selector,
        vehicle_kmh: kmh,
        engine_rpm: 2000.0,
        plant_ok: true,
        driver_ok: true,
        engaged: [3, 4],
        ..Inputs::default()
    }
}

/// The force of a force command [N]; panics on any other command.
pub(crate) fn force(c: ClutchCmd) -> f64 {
    match c {
        ClutchCmd::Force(f) => f,
        c => panic!("not a force command: {c:?}"),
    }
}

/// The angle of a position command [rad]; panics on any other command.
pub(crate) fn position(c: ClutchCmd) -> f64 {
    match c {
        ClutchCmd::Position(a) => a,
        c => panic!("not a position command: {c:?}"),
    }
}

/// `a` and `b` agree to 1e-9 (relative, or absolute near zero).
pub(crate) fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * b.abs().max(1.0)
}

/// The road speed [km/h] at which gear `g` turns the engine at `rpm` under `cal`.
pub(crate) fn road_kmh(cal: &Calibration, rpm: f64, g: Gear) -> f64 {
    rpm / cal.engine_rpm_at_road_speed(1.0, g)
}
