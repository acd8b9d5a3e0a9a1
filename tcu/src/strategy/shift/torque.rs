//! The torque phase: the on-coming clutch takes over the torque while the off-going
//! one lets go.
use super::{carry_force, down_plan, let_go, CoastInertia, End, Release, Route, Shift, UpInertia};
use crate::strategy::slip_plan::{ramp, SlipPlan};
use crate::strategy::{Calibration, ClutchCmd, Inputs, Outputs};
use std::time::Duration;

/// The clutch forces [N] `t` into a torque phase, on-coming and off-going: the one up
/// from zero to `carry`, the other down from `off_force0` to zero, over the torque
/// time; the handover of both torque phases.
fn handover(t: Duration, cal: &Calibration, carry: f64, off_force0: f64) -> (f64, f64) {
    let r = ramp(t, cal.torque_time);
    (carry * r, off_force0 * (1.0 - r))
}

/// The torque phase of an upshift.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct UpTorque {
    pub(super) route: Route,
    pub(super) since: Duration,
    /// Off-going force at the start of the phase [N], ramped out from there.
    pub(super) off_force0: f64,
    pub(super) release: Release,
    /// A coast upshift's drag handover: when the off-going force came down to what
    /// carries the drag, and that force [N].
    pub(super) drag_from: Option<(Duration, f64)>,
}

impl UpTorque {
    pub(super) fn step(
        mut self,
        now: Duration,
        i: &Inputs,
        cal: &Calibration,
        out: &mut Outputs,
    ) -> Shift {
        let over = if self.release.drag {
            self.hand_over_drag(now, i, cal, out)
        } else {
            let Route { off, on, .. } = self.route;
            let t = now.saturating_sub(self.since);
            let carry = carry_force(true, i, cal);
            let (on_force, off_force) = handover(t, cal, carry, self.off_force0);
            out.clutch[on] = ClutchCmd::Force(on_force);
            out.clutch[off] = self.release.or_force(now, cal, off_force);
            t >= cal.torque_time
        };
        if over {
            return Shift::UpInertia(UpInertia {
                route: self.route,
                since: now,
                plan: SlipPlan {
                    slip0: self.route.slip(i),
                    total: cal.inertia_time,
                },
                te0: i.engine_torque_nm,
            });
        }
        Shift::UpTorque(self)
    }

    /// A coast upshift's off-going clutch carries the engine's drag back from the
    /// wheels, which the on-coming one, slipping behind the engine, cannot take over:
    /// the drag has to fade on the off-going clutch alone. Released as a power-on one,
    /// the drag came off in the last 30-40 ms of the travel, where the diaphragm is
    /// stiff (-30 Nm to nothing, 30.8 m/s^3 after M -> D at 5400 rpm in 1st,
    /// `PROPTEST_RNG_SEED=19` with 1024 timelines). So the release goes on until the
    /// force is within twice what carries the drag (the position release falls past
    /// the carrying force itself between two cycles); from there the carrying force
    /// ramps out over the torque time. The step down to it is of the force the plates
    /// hold without slipping: no torque changes. The on-coming plates wait touching,
    /// as the fill left them: at a force of nothing they drift back into the
    /// clearance, and the inertia phase's first newtons closed it with a jump (30.1
    /// m/s^3, `PROPTEST_RNG_SEED=4`). Should the engine pull again (a tip-in), they
    /// take its torque along the same ramp. True once the phase is over: the clutch
    /// has let go (its actuator lags its ramp), or the downshift's timeout has passed,
    /// from the start of the phase or from the start of the ramp.
    fn hand_over_drag(
        &mut self,
        now: Duration,
        i: &Inputs,
        cal: &Calibration,
        out: &mut Outputs,
    ) -> bool {
        let Route { off, on, .. } = self.route;
        // What carries the drag: a downshift's rule, either way.
        let level = carry_force(false, i, cal) * cal.up_off_margin;
        let latch = (2.0 * level).max(cal.interlock_force_n);
        if self.drag_from.is_none() && i.normal_force_n[off] <= latch {
            self.drag_from = Some((now, i.normal_force_n[off].min(level)));
        }
        let (r, over) = match self.drag_from {
            None => {
                let t = now.saturating_sub(self.since);
                let off_force = self.off_force0 * (1.0 - ramp(t, cal.torque_time));
                out.clutch[off] = self.release.or_force(now, cal, off_force);
                (0.0, t >= cal.torque_time * cal.down_torque_timeout_factor)
            }
            Some((from, f0)) => {
                let t = now.saturating_sub(from);
                let r = ramp(t, cal.torque_time);
                out.clutch[off] = ClutchCmd::Force(f0 * (1.0 - r));
                (r, let_go(t, i, off, cal))
            }
        };
        let pull = carry_force(true, i, cal) * r;
        out.clutch[on] = if pull > 0.0 {
            ClutchCmd::Force(pull)
        } else {
            ClutchCmd::Position(cal.kiss(on))
        };
        over
    }
}

/// The torque phase of a downshift: after the inertia phase (power-on) or before it
/// (coast).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct DownTorque {
    pub(super) route: Route,
    pub(super) since: Duration,
    /// Off-going force at the start of the phase [N], ramped out from there.
    pub(super) off_force0: f64,
    /// Power-on (the end phase next), else coast (the inertia phase next).
    pub(super) power: bool,
}

impl DownTorque {
    pub(super) fn step(
        self,
        now: Duration,
        i: &Inputs,
        cal: &Calibration,
        out: &mut Outputs,
    ) -> Shift {
        let Route { off, on, .. } = self.route;
        let t = now.saturating_sub(self.since);
        let slip = self.route.slip(i);
        // Power-on: the on-coming clutch takes the engine torque; coast: it takes the
        // drag torque (its slip is negative, it pulls the engine along).
        let (on_force, off_force) = handover(t, cal, carry_force(false, i, cal), self.off_force0);
        out.clutch[on] = ClutchCmd::Force(on_force);
        out.clutch[off] = ClutchCmd::Force(off_force);
        // Over only once the off-going clutch has let go, so both never carry torque
        // beyond this overlap.
        if let_go(t, i, off, cal) {
            return if self.power {
                End::enter(self.route, now, false)
            } else {
                Shift::CoastInertia(CoastInertia {
                    route: self.route,
                    since: now,
                    plan: down_plan(slip, cal),
                })
            };
        }
        Shift::DownTorque(self)
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{steady, DOWN, UP};
    use super::*;
    use crate::strategy::test_util::{force, ms};

    fn up_torque() -> UpTorque {
        UpTorque {
            route: UP,
            since: ms(0),
            off_force0: 2000.0,
            release: Release {
                off: 0,
                start: ms(0),
                angle0: 20.0,
                drag: false,
            },
            drag_from: None,
        }
    }

    #[test]
    fn the_upshift_hands_the_torque_over_along_a_ramp() {
        let cal = Calibration::default();
        let mut out = Outputs::default();
        let mut i = steady(30.0);
        i.input_rpm[1] = 1500.0;
        let next = up_torque().step(ms(100), &i, &cal, &mut out);
        // Halfway: 500 of the 1000 N on, 1000 of the 2000 N off.
        assert_eq!(
            out.clutch,
            [ClutchCmd::Force(1000.0), ClutchCmd::Force(500.0)]
        );
        assert!(matches!(next, Shift::UpTorque(_)));
        match up_torque().step(ms(200), &i, &cal, &mut out) {
            Shift::UpInertia(s) => {
                assert_eq!((s.plan.slip0, s.plan.total, s.te0), (500.0, ms(600), 78.0));
            }
            s => panic!("{s:?}"),
        }
        assert!((force(out.clutch[1]) - 1000.0).abs() < 1e-9);
    }

    #[test]
    fn by_position_the_off_going_clutch_follows_the_release() {
        let cal = Calibration::force_aided();
        let mut out = Outputs::default();
        up_torque().step(ms(120), &steady(30.0), &cal, &mut out);
        // Half of the 240 ms release from 20 to 7.29 rad.
        assert_eq!(
            out.clutch[0],
            ClutchCmd::Position(20.0 + (7.29 - 20.0) * 0.5)
        );
    }

    #[test]
    fn a_coast_upshift_lets_the_drag_fade_on_the_off_going_clutch() {
        // The engine drags 39 Nm (500 N of clutch force carries it, 600 N with the
        // margin); the off-going clutch goes out by position first.
        let cal = Calibration::force_aided();
        let mut i = steady(0.0);
        i.engine_torque_nm = -500.0 * cal.torque_per_newton;
        let mut s = up_torque();
        s.release.drag = true;
        let step = |s: UpTorque, t: u64, f: f64, out: &mut Outputs| {
            let i = Inputs {
                normal_force_n: [f, 0.0],
                ..i
            };
            s.step(ms(t), &i, &cal, out)
        };
        let mut out = Outputs::default();
        // Still well above it: the release by position goes on, past the torque time.
        let Shift::UpTorque(s) = step(s, 200, 1300.0, &mut out) else {
            panic!("over before the drag has gone");
        };
        assert!(matches!(out.clutch[0], ClutchCmd::Position(_)), "{out:?}");
        // Within twice it: from there, what carries the drag ramps out in force.
        let Shift::UpTorque(s) = step(s, 210, 1100.0, &mut out) else {
            panic!();
        };
        assert!((force(out.clutch[0]) - 600.0).abs() < 1e-9, "{out:?}");
        // The on-coming plates wait touching: nothing for them to carry.
        assert_eq!(out.clutch[1], ClutchCmd::Position(cal.kiss(1)));
        let Shift::UpTorque(s) = step(s, 310, 320.0, &mut out) else {
            panic!();
        };
        assert!((force(out.clutch[0]) - 300.0).abs() < 1e-9, "{out:?}");
        // The ramp is over, the actuator still lags it: not over until it has let go.
        let Shift::UpTorque(s) = step(s, 410, 80.0, &mut out) else {
            panic!("over with 80 N still on the plates");
        };
        assert_eq!(out.clutch[0], ClutchCmd::Force(0.0));
        assert!(matches!(step(s, 420, 20.0, &mut out), Shift::UpInertia(_)));
    }

    #[test]
    fn a_tip_in_during_a_coast_upshift_hands_the_pull_to_the_on_coming_clutch() {
        let cal = Calibration::force_aided();
        let mut i = steady(0.0);
        i.engine_torque_nm = -500.0 * cal.torque_per_newton;
        i.normal_force_n = [1100.0, 0.0];
        let mut s = up_torque();
        s.release.drag = true;
        let mut out = Outputs::default();
        let Shift::UpTorque(s) = s.step(ms(100), &i, &cal, &mut out) else {
            panic!();
        };
        // Half the ramp later the engine pulls 78 Nm (1000 N): the on-coming clutch
        // takes half of it, the off-going one keeps half of the drag's force.
        i.engine_torque_nm = 78.0;
        let Shift::UpTorque(_) = s.step(ms(200), &i, &cal, &mut out) else {
            panic!();
        };
        assert!((force(out.clutch[1]) - 500.0).abs() < 1e-9, "{out:?}");
        assert!((force(out.clutch[0]) - 300.0).abs() < 1e-9, "{out:?}");
    }

    fn down_torque(power: bool) -> DownTorque {
        DownTorque {
            route: DOWN,
            since: ms(0),
            off_force0: 1000.0,
            power,
        }
    }

    #[test]
    fn the_downshift_torque_phase_waits_for_the_off_going_clutch_to_let_go() {
        let cal = Calibration::default();
        let mut out = Outputs::default();
        let mut i = steady(30.0);
        i.normal_force_n[0] = 100.0;
        let step = |s: DownTorque, t: u64, i: &Inputs, out: &mut Outputs| {
            s.step(ms(t), i, &cal, out).phase()
        };
        use crate::strategy::Phase::*;
        assert_eq!(step(down_torque(true), 200, &i, &mut out), Torque);
        assert_eq!(step(down_torque(true), 390, &i, &mut out), Torque);
        // At twice the torque time it ends anyway.
        assert_eq!(step(down_torque(true), 400, &i, &mut out), End);
        i.normal_force_n[0] = 49.0;
        assert_eq!(step(down_torque(true), 200, &i, &mut out), End);
        assert_eq!(
            out.clutch,
            [ClutchCmd::Force(0.0), ClutchCmd::Force(1000.0)]
        );
        // Coast: the inertia phase next, planned from the (negative) slip.
        i.engine_rpm = 1700.0;
        match down_torque(false).step(ms(200), &i, &cal, &mut out) {
            Shift::CoastInertia(c) => assert_eq!((c.plan.slip0, c.plan.total), (-300.0, ms(400))),
            s => panic!("{s:?}"),
        }
    }
}
