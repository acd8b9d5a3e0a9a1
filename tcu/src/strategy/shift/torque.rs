//! The torque phase: the on-coming clutch takes over the torque while the off-going
//! one lets go.
use super::{carry_force, down_plan, CoastInertia, End, Release, Route, Shift, UpInertia};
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
}

impl UpTorque {
    pub(super) fn step(
        self,
        now: Duration,
        i: &Inputs,
        cal: &Calibration,
        out: &mut Outputs,
    ) -> Shift {
        let Route { off, on, .. } = self.route;
        let t = now.saturating_sub(self.since);
        let carry = carry_force(true, i, cal);
        let (on_force, off_force) = handover(t, cal, carry, self.off_force0);
        out.clutch[on] = ClutchCmd::Force(on_force);
        out.clutch[off] = self.release.or_force(now, cal, off_force);
        if t >= cal.torque_time {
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
        // Over only once the off-going clutch has let go (its actuator lags its ramp),
        // so both never carry torque beyond this overlap.
        let released = i.normal_force_n[off] < cal.interlock_force_n;
        if t >= cal.torque_time
            && (released || t >= cal.torque_time * cal.down_torque_timeout_factor)
        {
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
            },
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
