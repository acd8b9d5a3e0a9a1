//! The fill phase: the on-coming actuator travels to the kiss point in position mode,
//! while the off-going clutch comes down to just above what it carries.
use super::{DownTorque, PowerInertia, Route, Shift, UpTorque};
use crate::strategy::slip_plan::{ramp, SlipPlan};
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
    fn step(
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
            cal.kiss_angle_rad - cal.power_down_wait_tols * cal.fill_kiss_tol_rad
        } else {
            cal.kiss_angle_rad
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
    /// Off-going motor angle at the start [rad].
    pub(super) angle0: f64,
}

impl Release {
    pub(super) fn cmd(&self, now: Duration, cal: &Calibration) -> ClutchCmd {
        let r = ramp(now.saturating_sub(self.start), cal.off_release_time);
        let kiss = cal.kiss_angle_rad - cal.off_release_undershoot_rad;
        ClutchCmd::Position(self.angle0.max(kiss) + (kiss - self.angle0.max(kiss)) * r)
    }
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
        let carry = cal.force_for(i.engine_torque_nm.max(0.0));
        // Off-going clutch: down to just above what the engine needs, so it can let
        // go; ramped over the fill, since a step from the holding force makes its
        // position loop overshoot into the clearance (a torque hole). The ramp is slow
        // at first, where the diaphragm is soft and a newton takes more motor travel,
        // so the actuator can follow it.
        let r = ramp(t, cal.fill_time);
        let target = (carry * cal.up_off_margin).min(self.off_force0);
        let off_cmd = self.off_force0 + (target - self.off_force0) * r * r;
        out.clutch[off] = if cal.off_release_by_position {
            self.release.cmd(now, cal)
        } else {
            ClutchCmd::Force(off_cmd)
        };
        let at_kiss = self.approach.step(false, i, on, cal, out);
        if (at_kiss && t >= cal.fill_time) || t >= cal.fill_timeout {
            // Ramp the off-going clutch out from where it is: if its actuator is still
            // on the way down, a jump to the target would overshoot.
            return Shift::UpTorque(UpTorque {
                route: self.route,
                since: now,
                off_force0: i.normal_force_n[off].clamp(target, off_cmd.max(target)),
                release: self.release,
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
        let te = i.engine_torque_nm;
        let slip = i.engine_rpm - i.input_rpm[on];
        // Off-going: down to just above what it carries, so it can slip.
        let r = ramp(t, cal.fill_time);
        let target = (cal.force_for(te.abs()) * cal.down_off_margin)
            .max(cal.interlock_force_n * cal.down_off_floor_factor)
            .min(self.off_force0);
        let off_cmd = self.off_force0 + (target - self.off_force0) * r * r;
        out.clutch[off] = ClutchCmd::Force(off_cmd);
        let at_kiss = self.approach.step(self.power, i, on, cal, out);
        if (at_kiss && t >= cal.fill_time) || t >= cal.fill_timeout {
            return if self.power {
                Shift::PowerInertia(PowerInertia {
                    route: self.route,
                    since: now,
                    plan: SlipPlan {
                        slip0: slip.min(0.0),
                        total: cal.down_inertia_time,
                    },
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
