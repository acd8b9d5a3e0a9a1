//! The fill phase: the on-coming actuator travels to the kiss point in position mode,
//! while the off-going clutch comes down to just above what it carries.
use super::UpTorque;
use super::{carry_force, down_plan, power_wait_angle, DownTorque, PowerInertia, Route, Shift};
use crate::strategy::slip_plan::ramp;
use crate::strategy::{Calibration, ClutchCmd, Inputs, Outputs};
use std::time::Duration;

/// The on-coming actuator's way to the kiss point (the fill profile of the calibration).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) struct KissApproach {
    /// The target has dropped back from the boost to the kiss point.
    braking: bool,
}

impl KissApproach {
    /// Commands the on-coming clutch `on`; true once its motor is at the kiss point.
    /// `power`: a power-on downshift, whose on-coming clutch waits through the inertia
    /// phase first.
    pub(crate) fn step(
        &mut self,
        power: bool,
        i: &Inputs,
        on: usize,
        cal: &Calibration,
        out: &mut Outputs,
    ) -> bool {
        // A power-on downshift's fill ends just short of touching, so it drags on no
        // second gear.
        let kiss = if power {
            power_wait_angle(cal, on)
        } else {
            cal.kiss(on)
        };
        // Extrapolated to now, so the braking point does not depend on where the
        // plant's status falls within the TCU's cycle.
        let age = i.motor_age[on].min(cal.motor_age_max).as_secs_f64();
        let angle_now = i.motor_angle_rad[on] + i.motor_speed_rad_s[on] * age;
        if angle_now >= kiss - cal.fill_brake_rad {
            self.braking = true;
        }
        // (The boost-and-brake profile overshoots by about one TCU cycle of travel;
        // the power-on downshift aims straight at its point and lets the position loop
        // slow the motor down: a few tens of ms more, no contact.)
        let aim = if self.braking || power {
            kiss
        } else {
            kiss + cal.fill_boost_rad
        };
        out.clutch[on] = ClutchCmd::Position(aim);
        i.motor_angle_rad[on] >= kiss - cal.fill_kiss_tol_rad
    }
}

/// An upshift's off-going clutch released in position mode (see
/// `Calibration::off_release_by_position`): its motor angle moves at a steady rate from
/// where it was when the shift started to short of the kiss point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Release {
    pub(super) start: Duration,
    /// The off-going clutch.
    pub(super) off: usize,
    /// Off-going motor angle at the start [rad].
    pub(super) angle0: f64,
    /// The engine dragged when the shift started (a coast upshift): the off-going
    /// clutch carries the wheels' torque back to the engine, which no on-coming clutch,
    /// slipping behind the engine, can take over (see [`super::UpTorque`]). The fill
    /// and the torque phase read it, whether the release is by position or by force.
    pub(super) drag: bool,
}

impl Release {
    pub(super) fn cmd(&self, now: Duration, cal: &Calibration) -> ClutchCmd {
        let r = ramp(now.saturating_sub(self.start), cal.off_release_time);
        let kiss = cal.kiss(self.off) - cal.off_release_undershoot_rad;
        ClutchCmd::Position(self.angle0.max(kiss) + (kiss - self.angle0.max(kiss)) * r)
    }

    /// The off-going command of an upshift's fill and torque phase: this release when
    /// the calibration releases by position, else `force` [N].
    pub(super) fn or_force(&self, now: Duration, cal: &Calibration, force: f64) -> ClutchCmd {
        if cal.off_release_by_position {
            self.cmd(now, cal)
        } else {
            ClutchCmd::Force(force)
        }
    }
}

/// The off-going force [N] `r` into a fill, from `from` down to `to` along r^2: slow at
/// first, where the diaphragm is soft; both fills ramp so.
fn fill_ramp(from: f64, to: f64, r: f64) -> f64 {
    from + (to - from) * r * r
}

/// A fill is over at the kiss point once the fill time is up, or at its timeout: the
/// same rule for both fills.
fn fill_over(at_kiss: bool, t: Duration, cal: &Calibration) -> bool {
    (at_kiss && t >= cal.fill_time) || t >= cal.fill_timeout
}

/// The fill of an upshift.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct UpFill {
    pub(super) route: Route,
    pub(super) since: Duration,
    /// Off-going force when the shift started [N].
    pub(super) off_force0: f64,
    pub(super) approach: KissApproach,
    pub(super) release: Release,
}

impl UpFill {
    pub(super) fn step(
        mut self,
        now: Duration,
        i: &Inputs,
        cal: &Calibration,
        out: &mut Outputs,
    ) -> Shift {
        let Route { off, on, .. } = self.route;
        let t = now.saturating_sub(self.since);
        // What the off-going clutch carries: the engine's pull, or, in a coast upshift,
        // its drag as a downshift's does (released by force, the fill would else shed the
        // drag at its end).
        let carry = carry_force(!self.release.drag, i, cal);
        // Off-going clutch: down to just above what the engine needs, so it can let
        // go; ramped over the fill, since a step from the holding force makes its
        // position loop overshoot into the clearance (a torque hole). The ramp is slow
        // at first, where the diaphragm is soft and a newton takes more motor travel,
        // so the actuator can follow it.
        let r = ramp(t, cal.fill_time);
        let target = (carry * cal.up_off_margin).min(self.off_force0);
        let off_cmd = fill_ramp(self.off_force0, target, r);
        out.clutch[off] = self.release.or_force(now, cal, off_cmd);
        let at_kiss = self.approach.step(false, i, on, cal, out);
        if fill_over(at_kiss, t, cal) {
            // Ramp the off-going clutch out from where it is: if its actuator is still
            // on the way down, a jump to the target would overshoot.
            return Shift::UpTorque(UpTorque {
                route: self.route,
                since: now,
                off_force0: i.normal_force_n[off].clamp(target, off_cmd.max(target)),
                release: self.release,
                drag_from: None,
            });
        }
        Shift::UpFill(self)
    }
}

/// The fill of a downshift, power-on or coast.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct DownFill {
    pub(super) route: Route,
    pub(super) since: Duration,
    /// Off-going force when the shift started [N].
    pub(super) off_force0: f64,
    pub(super) approach: KissApproach,
    /// Power-on (the inertia phase next), else coast (the torque phase next).
    pub(super) power: bool,
}

impl DownFill {
    pub(super) fn step(
        mut self,
        now: Duration,
        i: &Inputs,
        cal: &Calibration,
        out: &mut Outputs,
    ) -> Shift {
        let Route { off, on, .. } = self.route;
        let t = now.saturating_sub(self.since);
        let slip = self.route.slip(i);
        // Off-going: down to just above what it carries, so it can slip.
        let r = ramp(t, cal.fill_time);
        let target = (carry_force(false, i, cal) * cal.down_off_margin)
            .max(cal.interlock_force_n * cal.down_off_floor_factor)
            .min(self.off_force0);
        let off_cmd = fill_ramp(self.off_force0, target, r);
        out.clutch[off] = ClutchCmd::Force(off_cmd);
        let at_kiss = self.approach.step(self.power, i, on, cal, out);
        if fill_over(at_kiss, t, cal) {
            return if self.power {
                Shift::PowerInertia(PowerInertia {
                    route: self.route,
                    since: now,
                    plan: down_plan(slip, cal),
                })
            } else {
                Shift::DownTorque(DownTorque {
                    route: self.route,
                    since: now,
                    off_force0: off_cmd,
                    power: false,
                })
            };
        }
        Shift::DownFill(self)
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{steady, DOWN, UP};
    use super::*;
    use crate::strategy::test_util::{force, ms, position};

    /// Where the approach aims, and whether it is at the kiss point, for the
    /// on-coming motor (clutch 2) at `angle`, turning at `speed`, its status `age` old.
    fn aim(a: &mut KissApproach, power: bool, angle: f64, speed: f64, age: u64) -> (f64, bool) {
        let cal = Calibration::force_aided();
        let mut i = steady(30.0);
        i.motor_angle_rad[1] = angle;
        i.motor_speed_rad_s[1] = speed;
        i.motor_age[1] = ms(age);
        let mut out = Outputs::default();
        let at = a.step(power, &i, 1, &cal, &mut out);
        (position(out.clutch[1]), at)
    }

    #[test]
    fn the_fill_boosts_then_brakes_once_near_the_kiss_point() {
        // Force-aided: the profile's kiss point, boost 3 rad beyond, brake from 4.7 short.
        let kiss = Calibration::force_aided().kiss_angle_rad;
        let mut a = KissApproach::default();
        assert_eq!(aim(&mut a, false, 0.0, 0.0, 0), (kiss + 3.0, false));
        // 3.0 rad and 100 rad/s for 10 ms: 4.0 rad now, past kiss - 4.7 = 3.59.
        assert_eq!(aim(&mut a, false, 3.0, 100.0, 10), (kiss, false));
        // Braking holds even if the angle falls back.
        assert_eq!(aim(&mut a, false, 1.0, 0.0, 0), (kiss, false));
        // At the kiss point within 0.3 rad.
        assert_eq!(aim(&mut a, false, kiss - 0.25, 0.0, 0), (kiss, true));
    }

    #[test]
    fn the_extrapolation_covers_at_most_20_ms_of_status_age() {
        // 1.0 rad + 100 rad/s * 20 ms = 3.0 < 3.59: still boosting (50 ms would say 6.0).
        let kiss = Calibration::force_aided().kiss_angle_rad;
        let mut a = KissApproach::default();
        assert_eq!(aim(&mut a, false, 1.0, 100.0, 50), (kiss + 3.0, false));
        assert_eq!(aim(&mut a, false, 1.0, 100.0, 26), (kiss + 3.0, false));
        let mut a = KissApproach::default();
        assert_eq!(aim(&mut a, false, 1.6, 100.0, 50), (kiss, false));
    }

    #[test]
    fn a_power_on_downshift_fills_to_short_of_the_kiss_point_without_boost() {
        let kiss = Calibration::force_aided().kiss_angle_rad;
        let mut a = KissApproach::default();
        let (p, at) = aim(&mut a, true, 0.0, 0.0, 0);
        assert!((p - (kiss - 0.6)).abs() < 1e-12 && !at, "{p}");
        let (_, at) = aim(&mut a, true, 7.4, 0.0, 0);
        assert!(at);
    }

    #[test]
    fn the_position_release_moves_steadily_to_the_kiss_point() {
        let cal = Calibration::default();
        let r = Release {
            off: 0,
            start: ms(0),
            angle0: 20.0,
            drag: false,
        };
        assert_eq!(position(r.cmd(ms(150), &cal)), 14.0);
        assert_eq!(position(r.cmd(ms(300), &cal)), cal.kiss_angle_rad);
        assert_eq!(position(r.cmd(ms(900), &cal)), cal.kiss_angle_rad);
        // Already short of the kiss point: it stays at the kiss point.
        let r = Release {
            off: 0,
            start: ms(0),
            angle0: 5.0,
            drag: false,
        };
        assert_eq!(position(r.cmd(ms(100), &cal)), cal.kiss_angle_rad);
        // Force-aided: 1 rad short of its kiss point, over 240 ms.
        let r = Release {
            off: 0,
            start: ms(100),
            angle0: 20.0,
            drag: false,
        };
        let fa = Calibration::force_aided();
        let p = position(r.cmd(ms(340), &fa));
        assert!((p - (fa.kiss_angle_rad - 1.0)).abs() < 1e-12, "{p}");
    }

    #[test]
    fn each_clutch_aims_at_its_own_learned_kiss_point() {
        let mut cal = Calibration::force_aided();
        cal.learned_kiss_rad = [Some(9.0), Some(10.0)];
        // The on-coming clutch 2's fill boosts past its own 10 rad; a power-on
        // downshift's waits 0.6 rad short of it.
        let mut i = steady(30.0);
        i.motor_angle_rad[1] = 0.0;
        let mut out = Outputs::default();
        KissApproach::default().step(false, &i, 1, &cal, &mut out);
        assert_eq!(position(out.clutch[1]), 10.0 + 3.0);
        KissApproach::default().step(true, &i, 1, &cal, &mut out);
        assert!((position(out.clutch[1]) - 9.4).abs() < 1e-12);
        // The off-going clutch 1 is released to 1 rad short of its own 9 rad, clutch 2
        // of its 10.
        for (off, end) in [(0, 8.0), (1, 9.0)] {
            let r = Release {
                off,
                start: ms(0),
                angle0: 20.0,
                drag: false,
            };
            assert!(
                (position(r.cmd(ms(240), &cal)) - end).abs() < 1e-12,
                "{off}"
            );
        }
    }

    fn up_fill() -> UpFill {
        UpFill {
            route: UP,
            since: ms(0),
            off_force0: 3000.0,
            approach: KissApproach::default(),
            release: Release {
                off: 0,
                start: ms(0),
                angle0: 20.0,
                drag: false,
            },
        }
    }

    #[test]
    fn the_upshift_fill_ramps_the_off_going_force_down_to_1_2_times_the_need() {
        let cal = Calibration::default();
        let mut out = Outputs::default();
        let mut i = steady(30.0);
        i.motor_angle_rad[1] = 0.0;
        // 78 Nm need 1000 N: the target is 1200 N, reached along r^2.
        let next = up_fill().step(ms(50), &i, &cal, &mut out);
        assert_eq!(force(out.clutch[0]), 3000.0 - 1800.0 * 0.25);
        assert!(matches!(next, Shift::UpFill(_)));
        up_fill().step(ms(100), &i, &cal, &mut out);
        assert!((force(out.clutch[0]) - 1200.0).abs() < 1e-9);
    }

    #[test]
    fn the_torque_phase_ramps_out_from_the_force_the_off_going_clutch_has() {
        // A fill that times out at 50 ms, when the command is at 2550 N.
        let cal = Calibration {
            fill_timeout: ms(50),
            ..Calibration::default()
        };
        let mut i = steady(30.0);
        i.motor_angle_rad[1] = 0.0;
        let mut from = |n: f64| {
            i.normal_force_n[0] = n;
            match up_fill().step(ms(50), &i, &cal, &mut Outputs::default()) {
                Shift::UpTorque(t) => t.off_force0,
                s => panic!("{s:?}"),
            }
        };
        assert_eq!(from(2000.0), 2000.0);
        assert_eq!(from(2600.0), 2550.0);
        assert!((from(1000.0) - 1200.0).abs() < 1e-9);
    }

    fn down_fill(power: bool) -> DownFill {
        DownFill {
            route: DOWN,
            since: ms(0),
            off_force0: 3000.0,
            approach: KissApproach::default(),
            power,
        }
    }

    #[test]
    fn the_downshift_fill_keeps_twice_the_interlock_force_and_hands_on_its_slip() {
        let cal = Calibration::default();
        let mut out = Outputs::default();
        let mut i = steady(0.0);
        i.engine_torque_nm = 0.0;
        i.motor_angle_rad[1] = 0.0;
        // No torque: the off-going force comes down to 2 * 50 N, not to zero.
        let next = down_fill(false).step(ms(100), &i, &cal, &mut out);
        assert!((force(out.clutch[0]) - 100.0).abs() < 1e-9);
        assert!(
            matches!(next, Shift::DownFill(_)),
            "waits for the kiss point"
        );
        // Times out at 150 ms; coast: the torque phase, from the force commanded.
        match down_fill(false).step(ms(150), &i, &cal, &mut out) {
            Shift::DownTorque(t) => assert!((t.off_force0 - 100.0).abs() < 1e-9 && !t.power),
            s => panic!("{s:?}"),
        }
        // Power-on: the inertia phase, planned from the slip (engine 500 rpm slow).
        i.input_rpm[1] = 2500.0;
        match down_fill(true).step(ms(150), &i, &cal, &mut out) {
            Shift::PowerInertia(p) => assert_eq!((p.plan.slip0, p.plan.total), (-500.0, ms(400))),
            s => panic!("{s:?}"),
        }
    }
}
