//! A clutch-to-clutch shift as typed states, one per phase, in the style of rustls'
//! state machines: each state holds only its own data, and its `step` consumes it and
//! returns the state of the next cycle, so no phase can read a value another phase has
//! not measured yet, and the phase order is written in the transitions.
//!
//! - upshift: [`UpFill`] -> [`UpTorque`] -> [`UpInertia`] -> [`End`];
//! - power-on downshift: [`DownFill`] -> [`PowerInertia`] -> [`DownTorque`] -> [`End`];
//! - coast downshift: [`DownFill`] -> [`DownTorque`] -> [`CoastInertia`] -> [`End`].
mod end;
mod fill;
mod inertia;
mod torque;

pub(crate) use end::End;
pub(crate) use fill::{DownFill, KissApproach, Release, UpFill};
pub(crate) use inertia::{CoastInertia, PowerInertia, UpInertia};
pub(crate) use torque::{DownTorque, UpTorque};

use super::{Calibration, Gear, Inputs, Outputs, Phase};
use std::time::Duration;

/// The gears of a shift and their clutches: `off` going, `on` coming.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Route {
    pub(crate) from: Gear,
    pub(crate) to: Gear,
    pub(crate) off: usize,
    pub(crate) on: usize,
}

/// The shift in progress, in its phase.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Shift {
    UpFill(UpFill),
    UpTorque(UpTorque),
    UpInertia(UpInertia),
    DownFill(DownFill),
    PowerInertia(PowerInertia),
    DownTorque(DownTorque),
    CoastInertia(CoastInertia),
    End(End),
}

impl Shift {
    /// The fill of a shift along `route` starting at `now`. A downshift is a power-on
    /// one when the throttle is pressed (see the calibration).
    pub(crate) fn start(route: Route, now: Duration, i: &Inputs, cal: &Calibration) -> Shift {
        let off_force0 = i.normal_force_n[route.off].max(cal.force_for(i.engine_torque_nm.abs()));
        let approach = KissApproach::default();
        if route.to > route.from {
            Shift::UpFill(UpFill {
                route,
                since: now,
                off_force0,
                approach,
                release: Release {
                    start: now,
                    angle0: i.motor_angle_rad[route.off],
                },
            })
        } else {
            Shift::DownFill(DownFill {
                route,
                since: now,
                off_force0,
                approach,
                power: i.throttle_pct > cal.power_downshift_throttle_pct,
            })
        }
    }

    pub(crate) fn route(&self) -> Route {
        match self {
            Shift::UpFill(s) => s.route,
            Shift::UpTorque(s) => s.route,
            Shift::UpInertia(s) => s.route,
            Shift::DownFill(s) => s.route,
            Shift::PowerInertia(s) => s.route,
            Shift::DownTorque(s) => s.route,
            Shift::CoastInertia(s) => s.route,
            Shift::End(s) => s.route,
        }
    }

    /// The phase as `TCU_ShiftPhase` reports it.
    pub(crate) fn phase(&self) -> Phase {
        match self {
            Shift::UpFill(_) | Shift::DownFill(_) => Phase::Fill,
            Shift::UpTorque(_) | Shift::DownTorque(_) => Phase::Torque,
            Shift::UpInertia(_) | Shift::PowerInertia(_) | Shift::CoastInertia(_) => Phase::Inertia,
            Shift::End(_) => Phase::End,
        }
    }

    /// One control step at `now`: the clutch commands into `out`, and the state of the
    /// next step; None once the shift is over (the new gear is in).
    pub(crate) fn step(
        self,
        now: Duration,
        i: &Inputs,
        cal: &Calibration,
        out: &mut Outputs,
    ) -> Option<Shift> {
        Some(match self {
            Shift::UpFill(s) => s.step(now, i, cal, out),
            Shift::UpTorque(s) => s.step(now, i, cal, out),
            Shift::UpInertia(s) => s.step(now, i, cal, out),
            Shift::DownFill(s) => s.step(now, i, cal, out),
            Shift::PowerInertia(s) => s.step(now, i, cal, out),
            Shift::DownTorque(s) => s.step(now, i, cal, out),
            Shift::CoastInertia(s) => s.step(now, i, cal, out),
            Shift::End(s) => return s.step(now, i, cal, out),
        })
    }
}
