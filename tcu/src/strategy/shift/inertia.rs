//! The inertia phase: a slipping clutch brings the engine to the new gear's speed
//! along the half-cosine slip plan.
use super::{DownTorque, End, Route, Shift};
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
        let slip = i.engine_rpm - i.input_rpm[on];
        // Torque to slow the engine down along the plan, plus feedback.
        let (slip_ref, speed_up) = self.plan.at(t, cal.engine_inertia);
        let inertia_torque = -speed_up;
        if self.te0 > 0.0 && cal.upshift_torque_reduction > 0.0 {
            let cut = cal.upshift_torque_reduction * inertia_torque.max(0.0);
            out.torque_limit_nm = Some((self.te0 - cut).max(0.0));
        }
        let torque = i.engine_torque_nm + inertia_torque + cal.slip_gain * (slip - slip_ref);
        out.clutch[on] = ClutchCmd::Force(cal.force_for(torque.max(0.0)));
        if slip.abs() < cal.sync_slip_rpm || t >= self.plan.total * cal.inertia_timeout_factor {
            return Shift::End(End {
                route: self.route,
                since: now,
                up: true,
            });
        }
        Shift::UpInertia(self)
    }
}

/// The inertia phase of a power-on downshift, before the torque phase: the off-going
/// clutch slips and lets the engine run up along the plan.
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
        let slip = i.engine_rpm - i.input_rpm[on];
        // The on-coming clutch waits just short of the kiss point (touching, it would
        // drag the engine up on a second gear).
        out.clutch[on] = ClutchCmd::Position(
            cal.kiss_angle_rad - cal.power_down_wait_tols * cal.fill_kiss_tol_rad,
        );
        let (slip_ref, accel) = self.plan.at(t, cal.engine_inertia);
        let t_off = te - accel + cal.slip_gain * (slip - slip_ref);
        let f = cal.force_for(t_off.max(0.0));
        out.clutch[off] = ClutchCmd::Force(f);
        if slip > -cal.sync_slip_rpm || t >= self.plan.total * cal.inertia_timeout_factor {
            return Shift::DownTorque(DownTorque {
                route: self.route,
                since: now,
                off_force0: f,
                power: true,
            });
        }
        Shift::PowerInertia(self)
    }
}

/// The inertia phase of a coast downshift, after the torque phase: the on-coming
/// clutch pulls the engine up to the lower gear's speed.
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
        let slip = i.engine_rpm - i.input_rpm[on];
        out.clutch[off] = ClutchCmd::Open;
        let (slip_ref, accel) = self.plan.at(t, cal.engine_inertia);
        let t_on = -te + accel + cal.slip_gain * (slip_ref - slip);
        out.clutch[on] = ClutchCmd::Force(cal.force_for(t_on.max(0.0)));
        if slip > -cal.sync_slip_rpm || t >= self.plan.total * cal.inertia_timeout_factor {
            return Shift::End(End {
                route: self.route,
                since: now,
                up: false,
            });
        }
        Shift::CoastInertia(self)
    }
}
