//! The end phase, the same for every kind of shift: the off-going clutch open, the
//! on-coming one clamped from what it carries to its holding force.
use super::{Route, Shift};
use crate::strategy::slip_plan::ramp;
use crate::strategy::{Calibration, ClutchCmd, Inputs, Outputs};
use std::time::Duration;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct End {
    pub(super) route: Route,
    pub(super) since: Duration,
    /// An upshift carries the engine torque when it pulls (none when it drags); a
    /// downshift carries either way.
    pub(super) up: bool,
}

impl End {
    /// None once the shift is over (the new gear is in).
    pub(super) fn step(
        self,
        now: Duration,
        i: &Inputs,
        cal: &Calibration,
        out: &mut Outputs,
    ) -> Option<Shift> {
        let Route { off, on, .. } = self.route;
        let t = now.saturating_sub(self.since);
        let carry = if self.up {
            cal.force_for(i.engine_torque_nm.max(0.0))
        } else {
            cal.force_for(i.engine_torque_nm.abs())
        };
        out.clutch[off] = ClutchCmd::Open;
        let r = ramp(t, cal.end_time);
        let f = carry + (cal.hold_force_n - carry) * r;
        out.clutch[on] = ClutchCmd::Force(f);
        (t < cal.end_time).then_some(Shift::End(self))
    }
}
