//! The end phase, the same for every kind of shift: the off-going clutch open, the
//! on-coming one clamped from what it carries to its holding force.
use super::{carry_force, Route, Shift};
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
    /// The end phase of a shift along `route` from `now`: how every shift's last
    /// phase (upshift or downshift) is entered.
    pub(super) fn enter(route: Route, now: Duration, up: bool) -> Shift {
        Shift::End(End {
            route,
            since: now,
            up,
        })
    }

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
        let carry = carry_force(self.up, i, cal);
        out.clutch[off] = ClutchCmd::Open;
        let r = ramp(t, cal.end_time);
        let f = carry + (cal.hold_force_n - carry) * r;
        out.clutch[on] = ClutchCmd::Force(f);
        (t < cal.end_time).then_some(Shift::End(self))
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{steady, DOWN, UP};
    use super::*;
    use crate::strategy::test_util::{close, force, ms};

    fn end(route: Route, up: bool) -> End {
        End {
            route,
            since: ms(100),
            up,
        }
    }

    #[test]
    fn the_on_coming_clutch_is_clamped_from_what_it_carries_to_the_hold_force() {
        let cal = Calibration::default();
        let mut out = Outputs::default();
        let mut i = steady(30.0);
        // 78 Nm: 1000 N, halfway to 3000 N after 50 of the 100 ms.
        let s = end(UP, true).step(ms(150), &i, &cal, &mut out);
        assert!(s.is_some());
        assert!(close(force(out.clutch[1]), 2000.0));
        assert_eq!(out.clutch[0], ClutchCmd::Open);
        // Dragging: an upshift carries nothing, a downshift the drag.
        i.engine_torque_nm = -78.0;
        end(UP, true).step(ms(150), &i, &cal, &mut out);
        assert!(close(force(out.clutch[1]), 1500.0));
        end(DOWN, false).step(ms(150), &i, &cal, &mut out);
        assert!(close(force(out.clutch[1]), 2000.0));
        // Over after the end time.
        let s = end(DOWN, false).step(ms(200), &i, &cal, &mut out);
        assert!(s.is_none());
        assert_eq!(out.clutch[1], ClutchCmd::Force(3000.0));
    }
}
