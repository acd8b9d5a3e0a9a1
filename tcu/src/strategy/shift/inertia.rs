//! The inertia phase: a slipping clutch brings the engine to the new gear's speed
//! along the half-cosine slip plan.
use super::{down_synced, inertia_over, power_wait_angle, DownTorque, End, Route, Shift};
use crate::strategy::slip_plan::SlipPlan;
use crate::strategy::{Calibration, ClutchCmd, Inputs, Outputs};
use std::time::Duration;

/// The inertia phase of an upshift: the on-coming clutch slows the engine down.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct UpInertia {
    pub(super) route: Route,
    pub(super) since: Duration,
    pub(super) plan: SlipPlan,
    /// Engine torque at the start of the phase [Nm], what the torque limit cuts from.
    pub(super) te0: f64,
}

impl UpInertia {
    pub(super) fn step(
        self,
        now: Duration,
        i: &Inputs,
        cal: &Calibration,
        out: &mut Outputs,
    ) -> Shift {
        let Route { off, on, .. } = self.route;
        let t = now.saturating_sub(self.since);
        out.clutch[off] = ClutchCmd::Open;
        let slip = self.route.slip(i);
        // Torque to slow the engine down along the plan, plus feedback.
        let (slip_ref, speed_up) = self.plan.at(t, cal.engine_inertia);
        let inertia_torque = -speed_up;
        if self.te0 > 0.0 && cal.upshift_torque_reduction > 0.0 {
            let cut = cal.upshift_torque_reduction * inertia_torque.max(0.0);
            out.torque_limit_nm = Some((self.te0 - cut).max(0.0));
        }
        let torque = i.engine_torque_nm + inertia_torque + cal.slip_gain * (slip - slip_ref);
        // With the engine dragging as the phase begins (a coast upshift, or the foot
        // lifted in the torque phase), the plan asks for nothing at first: the engine
        // falls faster than it by itself. The plates then wait touching, not at a force
        // of nothing, where they drift back into the clearance and the first newtons
        // close it with a jump (0 to 745 N in 20 ms, 30.1 m/s^3 after M -> D at 5700 rpm
        // in 1st, `PROPTEST_RNG_SEED=4` with 1024 timelines; 14.5 touching).
        out.clutch[on] = if self.te0 <= 0.0 && torque <= 0.0 {
            ClutchCmd::Position(cal.kiss(on))
        } else {
            ClutchCmd::Force(cal.force_for(torque.max(0.0)))
        };
        if inertia_over(slip.abs() < cal.sync_slip_rpm, &self.plan, t, cal) {
            return End::enter(self.route, now, true);
        }
        Shift::UpInertia(self)
    }
}

/// The inertia phase of a power-on downshift, before the torque phase: the off-going
/// clutch slips and lets the engine run up along the plan. Should the pedal come off
/// before the engine is up (a kick-down cut short), nothing would bring it up: the
/// off-going clutch opens for want of torque to carry, the on-coming one waits, and the
/// car rolls in neutral until the phase times out and the end phase clamps on the
/// whole slip (0.8 s without drive, then 64 m/s^3 measured: PROPTEST_RNG_SEED=4). The
/// shift then goes on as a coast downshift: torque phase, then the on-coming clutch
/// pulls the engine up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PowerInertia {
    pub(super) route: Route,
    pub(super) since: Duration,
    pub(super) plan: SlipPlan,
}

impl PowerInertia {
    pub(super) fn step(
        self,
        now: Duration,
        i: &Inputs,
        cal: &Calibration,
        out: &mut Outputs,
    ) -> Shift {
        let Route { off, on, .. } = self.route;
        let t = now.saturating_sub(self.since);
        let te = i.engine_torque_nm;
        let slip = self.route.slip(i);
        // The on-coming clutch waits just short of the kiss point.
        out.clutch[on] = ClutchCmd::Position(power_wait_angle(cal, on));
        let (slip_ref, accel) = self.plan.at(t, cal.engine_inertia);
        let t_off = te - accel + cal.slip_gain * (slip - slip_ref);
        let f = cal.force_for(t_off.max(0.0));
        out.clutch[off] = ClutchCmd::Force(f);
        let synced = down_synced(slip, cal);
        let pedal_off = i.throttle_pct <= cal.power_downshift_throttle_pct;
        if inertia_over(synced, &self.plan, t, cal) || (pedal_off && !synced) {
            return Shift::DownTorque(DownTorque {
                route: self.route,
                since: now,
                off_force0: f,
                power: synced,
            });
        }
        Shift::PowerInertia(self)
    }
}

/// The inertia phase of a coast downshift, after the torque phase: the on-coming
/// clutch pulls the engine up to the lower gear's speed. That speed is taken from the
/// road speed, not from the on-coming clutch's shaft: the clutch's drag torque winds the
/// half shafts up, and in a low gear the shaft swings with them (±160 rpm in 2 -> 1 at
/// 12 km/h). Fed back, the swing grew with every cycle, and one of its peaks crossed the
/// engine's speed: a false sync, and the end phase clamped on 300 rpm of real slip
/// (30.6 m/s^3, `PROPTEST_RNG_SEED=1`; 14 m/s^3 measured against the road speed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct CoastInertia {
    pub(super) route: Route,
    pub(super) since: Duration,
    pub(super) plan: SlipPlan,
}

impl CoastInertia {
    pub(super) fn step(
        self,
        now: Duration,
        i: &Inputs,
        cal: &Calibration,
        out: &mut Outputs,
    ) -> Shift {
        let Route { off, on, .. } = self.route;
        let t = now.saturating_sub(self.since);
        let te = i.engine_torque_nm;
        let slip = i.engine_rpm - cal.engine_rpm_at_road_speed(i.vehicle_kmh, self.route.to);
        out.clutch[off] = ClutchCmd::Open;
        let (slip_ref, accel) = self.plan.at(t, cal.engine_inertia);
        let t_on = -te + accel + cal.slip_gain * (slip_ref - slip);
        out.clutch[on] = ClutchCmd::Force(cal.force_for(t_on.max(0.0)));
        if inertia_over(down_synced(slip, cal), &self.plan, t, cal) {
            return End::enter(self.route, now, false);
        }
        Shift::CoastInertia(self)
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{steady, DOWN, UP};
    use super::*;
    use crate::strategy::test_util::{close, force, ms, road_kmh};
    use crate::strategy::Phase;

    fn up_inertia(te0: f64) -> UpInertia {
        UpInertia {
            route: UP,
            since: ms(0),
            plan: SlipPlan {
                slip0: 400.0,
                total: ms(600),
            },
            te0,
        }
    }

    #[test]
    fn the_upshift_inertia_torque_is_taken_off_the_engine() {
        let cal = Calibration::default();
        let mut out = Outputs::default();
        let mut i = steady(30.0);
        // On plan at half-time: 200 rpm of slip left.
        i.input_rpm[1] = 1800.0;
        let next = up_inertia(100.0).step(ms(300), &i, &cal, &mut out);
        assert_eq!(next.phase(), Phase::Inertia);
        let pi = std::f64::consts::PI;
        let inertia = 0.2 * (400.0 * pi / 30.0) * (0.5 * pi) / 0.6;
        assert!((inertia - 21.9325).abs() < 1e-4, "{inertia}");
        assert!(close(out.torque_limit_nm.unwrap(), 100.0 - inertia));
        assert_eq!(out.clutch[0], ClutchCmd::Open);
        assert!(close(force(out.clutch[1]), (78.0 + inertia) / 0.078));
        // No limit when the engine was not pulling.
        let mut out = Outputs::default();
        up_inertia(0.0).step(ms(300), &i, &cal, &mut out);
        assert_eq!(out.torque_limit_nm, None);
    }

    #[test]
    fn a_coast_upshifts_on_coming_plates_wait_touching_until_the_plan_needs_them() {
        let cal = Calibration::force_aided();
        let mut i = steady(0.0);
        i.engine_torque_nm = -35.0;
        // At the plan's start it asks for no slowing down: the drag does more.
        i.input_rpm[1] = 1600.0;
        let mut out = Outputs::default();
        up_inertia(-35.0).step(ms(0), &i, &cal, &mut out);
        assert_eq!(out.clutch[1], ClutchCmd::Position(cal.kiss(1)));
        // Halfway and behind the plan: a force.
        i.input_rpm[1] = 1700.0;
        up_inertia(-35.0).step(ms(300), &i, &cal, &mut out);
        assert!(force(out.clutch[1]) > 100.0, "{out:?}");
    }

    #[test]
    fn the_upshift_inertia_phase_ends_at_sync_or_at_twice_its_plan() {
        let cal = Calibration::default();
        let mut out = Outputs::default();
        let mut i = steady(30.0);
        i.input_rpm[1] = 1960.0;
        assert_eq!(
            up_inertia(0.0).step(ms(10), &i, &cal, &mut out).phase(),
            Phase::Inertia
        );
        i.input_rpm[1] = 1961.0;
        assert_eq!(
            up_inertia(0.0).step(ms(10), &i, &cal, &mut out).phase(),
            Phase::End
        );
        i.input_rpm[1] = 1500.0;
        assert_eq!(
            up_inertia(0.0).step(ms(1190), &i, &cal, &mut out).phase(),
            Phase::Inertia
        );
        assert_eq!(
            up_inertia(0.0).step(ms(1200), &i, &cal, &mut out).phase(),
            Phase::End
        );
    }

    fn plan() -> SlipPlan {
        SlipPlan {
            slip0: -400.0,
            total: ms(400),
        }
    }

    #[test]
    fn a_power_on_downshift_lets_the_off_going_clutch_slip_the_engine_up() {
        let cal = Calibration::default();
        let mut out = Outputs::default();
        let mut i = steady(30.0);
        i.input_rpm[1] = 2400.0;
        let s = PowerInertia {
            route: DOWN,
            since: ms(0),
            plan: plan(),
        };
        // On plan at the start: the off-going clutch carries the engine torque.
        assert_eq!(s.step(ms(0), &i, &cal, &mut out).phase(), Phase::Inertia);
        assert!(close(force(out.clutch[0]), 1000.0));
        assert!(close(
            crate::strategy::test_util::position(out.clutch[1]),
            7.4
        ));
        // Synchronised within 40 rpm: the torque phase, from the force it had.
        i.input_rpm[1] = 2039.0;
        match s.step(ms(200), &i, &cal, &mut out) {
            Shift::DownTorque(t) => {
                assert!(t.power);
                assert_eq!(ClutchCmd::Force(t.off_force0), out.clutch[0]);
            }
            s => panic!("{s:?}"),
        }
    }

    #[test]
    fn a_power_on_downshift_whose_pedal_comes_off_goes_on_as_a_coast_downshift() {
        let cal = Calibration::default();
        let s = PowerInertia {
            route: DOWN,
            since: ms(0),
            plan: plan(),
        };
        // 400 rpm short of the lower gear, the pedal off: the torque phase at once,
        // and the coast inertia phase after it.
        let mut i = steady(0.0);
        i.engine_torque_nm = -15.0;
        i.input_rpm[1] = 2400.0;
        let mut out = Outputs::default();
        match s.step(ms(20), &i, &cal, &mut out) {
            Shift::DownTorque(t) => assert!(!t.power),
            s => panic!("{s:?}"),
        }
        // A pedal just above the power-on threshold keeps the power-on inertia phase.
        i.throttle_pct = cal.power_downshift_throttle_pct + 1.0;
        assert!(matches!(
            s.step(ms(20), &i, &cal, &mut out),
            Shift::PowerInertia(_)
        ));
        // Timed out short of sync with the pedal down: the coast path too, never an
        // end phase that clamps on the slip.
        match s.step(ms(800), &i, &cal, &mut out) {
            Shift::DownTorque(t) => assert!(!t.power),
            s => panic!("{s:?}"),
        }
    }

    #[test]
    fn a_coast_downshift_pulls_the_engine_up_with_the_on_coming_clutch() {
        let cal = Calibration::default();
        let mut out = Outputs::default();
        let mut i = steady(0.0);
        i.engine_torque_nm = -39.0;
        i.input_rpm[1] = 2400.0;
        i.vehicle_kmh = road_kmh(&cal, 2400.0, DOWN.to);
        let s = CoastInertia {
            route: DOWN,
            since: ms(0),
            plan: plan(),
        };
        assert_eq!(s.step(ms(0), &i, &cal, &mut out).phase(), Phase::Inertia);
        // 39 Nm of drag at the start of the plan: 500 N.
        assert!(close(force(out.clutch[1]), 500.0));
        assert_eq!(out.clutch[0], ClutchCmd::Open);
        assert_eq!(s.step(ms(790), &i, &cal, &mut out).phase(), Phase::Inertia);
        assert_eq!(s.step(ms(800), &i, &cal, &mut out).phase(), Phase::End);
    }

    #[test]
    fn a_coast_downshift_syncs_on_the_road_speed_not_on_the_shaking_shaft() {
        let cal = Calibration::default();
        let mut out = Outputs::default();
        let mut i = steady(0.0);
        i.engine_torque_nm = -20.0;
        i.engine_rpm = 1200.0;
        // The road puts the on-coming shaft at 1500 rpm; the half shafts' swing has it
        // at the engine's speed for a moment.
        i.vehicle_kmh = road_kmh(&cal, 1500.0, DOWN.to);
        i.input_rpm[1] = 1200.0;
        let s = CoastInertia {
            route: DOWN,
            since: ms(0),
            plan: SlipPlan {
                slip0: -300.0,
                total: ms(400),
            },
        };
        assert_eq!(s.step(ms(10), &i, &cal, &mut out).phase(), Phase::Inertia);
        // Pulled by the 300 rpm still to go, not by the shaft's reading.
        let f_short = force(out.clutch[1]);
        i.input_rpm[1] = 1800.0;
        s.step(ms(10), &i, &cal, &mut out);
        assert!(close(force(out.clutch[1]), f_short));
        // Synchronised once the engine is at the road's speed, whatever the shaft reads.
        i.engine_rpm = 1480.0;
        assert_eq!(s.step(ms(200), &i, &cal, &mut out).phase(), Phase::End);
    }
}
