//! The torque phase: the on-coming clutch takes over the torque while the off-going
//! one lets go.
use super::{CoastInertia, End, Release, Route, Shift, UpInertia};
use crate::strategy::slip_plan::{ramp, SlipPlan};
use crate::strategy::{Calibration, ClutchCmd, Inputs, Outputs};
use std::time::Duration;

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
        let carry = cal.force_for(i.engine_torque_nm.max(0.0));
        let r = ramp(t, cal.torque_time);
        out.clutch[on] = ClutchCmd::Force(carry * r);
        out.clutch[off] = if cal.off_release_by_position {
            self.release.cmd(now, cal)
        } else {
            ClutchCmd::Force(self.off_force0 * (1.0 - r))
        };
        if t >= cal.torque_time {
            return Shift::UpInertia(UpInertia {
                route: self.route,
                since: now,
                plan: SlipPlan {
                    slip0: i.engine_rpm - i.input_rpm[on],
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
        let slip = i.engine_rpm - i.input_rpm[on];
        let r = ramp(t, cal.torque_time);
        // Power-on: the on-coming clutch takes the engine torque; coast: it takes the
        // drag torque (its slip is negative, it pulls the engine along).
        out.clutch[on] = ClutchCmd::Force(cal.force_for(i.engine_torque_nm.abs()) * r);
        out.clutch[off] = ClutchCmd::Force(self.off_force0 * (1.0 - r));
        // Over only once the off-going clutch has let go (its actuator lags its ramp),
        // so both never carry torque beyond this overlap.
        let released = i.normal_force_n[off] < cal.interlock_force_n;
        if t >= cal.torque_time
            && (released || t >= cal.torque_time * cal.down_torque_timeout_factor)
        {
            return if self.power {
                Shift::End(End {
                    route: self.route,
                    since: now,
                    up: false,
                })
            } else {
                Shift::CoastInertia(CoastInertia {
                    route: self.route,
                    since: now,
                    plan: SlipPlan {
                        slip0: slip.min(0.0),
                        total: cal.down_inertia_time,
                    },
                })
            };
        }
        Shift::DownTorque(self)
    }
}
