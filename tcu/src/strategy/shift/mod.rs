//! A clutch-to-clutch shift as typed states, one per phase, in the style of rustls'
//! state machines: each state holds only its own data, and its `step` consumes it and
//! returns the state of the next cycle, so no phase can read a value another phase has
//! not measured yet, and the phase order is written in the transitions.
//!
//! - upshift: [`UpFill`] -> [`UpTorque`] -> [`UpInertia`] -> [`End`]; a coast upshift
//!   (the engine dragging) the same, its torque phase letting the drag fade on the
//!   off-going clutch, the on-coming one touching until its inertia phase asks for torque;
//! - power-on downshift: [`DownFill`] -> [`PowerInertia`] -> [`DownTorque`] -> [`End`],
//!   going on as a coast downshift ([`DownTorque`] -> [`CoastInertia`]) when the pedal
//!   comes off, or the phase times out, before the engine is up;
//! - coast downshift: [`DownFill`] -> [`DownTorque`] -> [`CoastInertia`] -> [`End`].
mod end;
mod fill;
mod inertia;
mod torque;

pub(crate) use end::End;
pub(crate) use fill::{DownFill, KissApproach, Release, UpFill};
pub(crate) use inertia::{CoastInertia, PowerInertia, UpInertia};
pub(crate) use torque::{DownTorque, UpTorque};

use super::slip_plan::SlipPlan;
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

impl Route {
    /// Slip of the on-coming clutch [rpm], engine minus its shaft: what every phase
    /// plans, feeds back and synchronises on.
    pub(super) fn slip(&self, i: &Inputs) -> f64 {
        i.engine_rpm - i.input_rpm[self.on]
    }
}

/// The force [N] the on-coming clutch carries for the engine torque: an upshift's only
/// when the engine pulls (none when it drags), a downshift's either way; one rule for
/// the fill, torque and end phases.
fn carry_force(up: bool, i: &Inputs, cal: &Calibration) -> f64 {
    if up {
        cal.force_for(i.engine_torque_nm.max(0.0))
    } else {
        cal.force_for(i.engine_torque_nm.abs())
    }
}

/// Where a power-on downshift's on-coming motor waits [rad], short of the kiss point
/// (touching, it would drag on a second gear): the fill aims there, the inertia phase
/// holds it there.
fn power_wait_angle(cal: &Calibration, on: usize) -> f64 {
    cal.kiss(on) - cal.power_down_wait_tols * cal.fill_kiss_tol_rad
}

/// The inertia plan of a downshift from the slip at its start, power-on or coast: the
/// engine only ever runs up to the lower gear, so never from a positive slip.
fn down_plan(slip: f64, cal: &Calibration) -> SlipPlan {
    SlipPlan {
        slip0: slip.min(0.0),
        total: cal.down_inertia_time,
    }
}

/// A torque phase whose off-going clutch has to let go before the next phase (a
/// downshift's, a coast upshift's) is over once its ramp is done and the clutch has let
/// go (its actuator lags its ramp), or at the timeout, `t` into its ramp.
fn let_go(t: Duration, i: &Inputs, off: usize, cal: &Calibration) -> bool {
    let released = i.normal_force_n[off] < cal.interlock_force_n;
    t >= cal.torque_time && (released || t >= cal.torque_time * cal.down_torque_timeout_factor)
}

/// An inertia phase is over once synchronised (`synced`), or at its timeout (a factor
/// of its plan): the same limit for every kind of shift.
fn inertia_over(synced: bool, plan: &SlipPlan, t: Duration, cal: &Calibration) -> bool {
    synced || t >= plan.total * cal.inertia_timeout_factor
}

/// A downshift has synchronised once its (negative) slip has come up to within the
/// sync band: power-on and coast alike.
fn down_synced(slip: f64, cal: &Calibration) -> bool {
    slip > -cal.sync_slip_rpm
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
                    off: route.off,
                    start: now,
                    angle0: i.motor_angle_rad[route.off],
                    drag: i.engine_torque_nm < 0.0,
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

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::strategy::test_util::{road_kmh, rolling};
    use crate::strategy::Selector;

    /// 1st -> 2nd: clutch 1 off, clutch 2 on.
    pub(crate) const UP: Route = Route {
        from: 1,
        to: 2,
        off: 0,
        on: 1,
    };
    /// 3rd -> 2nd: clutch 1 off, clutch 2 on.
    pub(crate) const DOWN: Route = Route {
        from: 3,
        to: 2,
        off: 0,
        on: 1,
    };

    /// A shift's inputs: both shafts and the engine at 2000 rpm (no slip), 78 Nm (1000 N
    /// of clutch force), the on-coming motor at the kiss point, the off-going clutch
    /// already open.
    pub(crate) fn steady(throttle_pct: f64) -> Inputs {
        let mut i = rolling(Selector::D, 30.0);
        i.throttle_pct = throttle_pct;
        i.input_rpm = [2000.0, 2000.0];
        i.engine_torque_nm = 78.0;
        i.motor_angle_rad = [20.0, 8.0];
        i
    }

    /// Steps `s` every 10 ms until it is over: the phases with the time [ms] each began.
    fn phases(mut s: Shift, i: &Inputs) -> Vec<(u64, Phase)> {
        let cal = Calibration::default();
        let mut seen = vec![(0, s.phase())];
        let mut out = Outputs::default();
        for ms in (10..3000).step_by(10) {
            let Some(next) = s.step(Duration::from_millis(ms), i, &cal, &mut out) else {
                seen.push((ms, Phase::Idle));
                return seen;
            };
            if next.phase() != s.phase() {
                seen.push((ms, next.phase()));
            }
            s = next;
        }
        panic!("the shift does not end: {seen:?}");
    }

    #[test]
    fn an_upshift_runs_fill_torque_inertia_end() {
        let i = steady(30.0);
        let s = Shift::start(UP, Duration::ZERO, &i, &Calibration::default());
        use Phase::*;
        // 100 ms fill, 200 ms torque, inertia over at once (no slip), 100 ms end.
        let want = [
            (0, Fill),
            (100, Torque),
            (300, Inertia),
            (310, End),
            (410, Idle),
        ];
        assert_eq!(phases(s, &i), want);
    }

    #[test]
    fn a_power_on_downshift_runs_the_inertia_phase_before_the_torque_phase() {
        let i = steady(30.0);
        let s = Shift::start(DOWN, Duration::ZERO, &i, &Calibration::default());
        assert!(matches!(s, Shift::DownFill(DownFill { power: true, .. })));
        use Phase::*;
        let want = [
            (0, Fill),
            (100, Inertia),
            (110, Torque),
            (310, End),
            (410, Idle),
        ];
        assert_eq!(phases(s, &i), want);
    }

    #[test]
    fn a_coast_downshift_runs_the_torque_phase_before_the_inertia_phase() {
        // 5 % is the power-on threshold itself: still coasting.
        let mut i = steady(5.0);
        i.vehicle_kmh = road_kmh(&Calibration::default(), 2000.0, DOWN.to);
        let s = Shift::start(DOWN, Duration::ZERO, &i, &Calibration::default());
        assert!(matches!(s, Shift::DownFill(DownFill { power: false, .. })));
        use Phase::*;
        let want = [
            (0, Fill),
            (100, Torque),
            (300, Inertia),
            (310, End),
            (410, Idle),
        ];
        assert_eq!(phases(s, &i), want);
    }

    #[test]
    fn the_fill_starts_from_the_larger_of_the_force_applied_and_the_force_needed() {
        let cal = Calibration::default();
        let mut i = steady(30.0);
        i.normal_force_n = [500.0, 0.0];
        i.engine_torque_nm = -156.0;
        let Shift::UpFill(f) = Shift::start(UP, Duration::ZERO, &i, &cal) else {
            panic!("an upshift starts with its fill");
        };
        assert!((f.off_force0 - 2000.0).abs() < 1e-9, "{}", f.off_force0);
        assert_eq!(f.release.angle0, 20.0);
        i.normal_force_n = [2500.0, 0.0];
        let s = Shift::start(DOWN, Duration::ZERO, &i, &cal);
        let Shift::DownFill(f) = s else { panic!() };
        assert_eq!(f.off_force0, 2500.0);
        assert_eq!((s.route(), s.phase()), (DOWN, Phase::Fill));
    }
}
