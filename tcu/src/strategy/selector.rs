//! The selector lever: P, N, R (refused above walking speed), D and M, and the safe state.
use super::{
    ClutchCmd, Gear, Inputs, Outputs, Phase, Refusal, Selector, ShiftRequest, Strategy, NEUTRAL,
    REVERSE,
};
use std::time::Duration;

impl Strategy {
    /// The step after the request edge: the lever's position decides between
    /// neutral, reverse and the forward gears; then a shift or driving in a gear.
    pub(super) fn step_selector(
        &mut self,
        now: Duration,
        i: &Inputs,
        frac: f64,
        request: Option<ShiftRequest>,
    ) {
        let refused = self.out.refused;
        // The speed sensor has no sign: the car rolls backwards once reverse moved it,
        // until it stops.
        // Reverse engaged, not just selected: a forward clutch still being let go
        // after R drives the car forwards.
        if self.gear == REVERSE && i.engaged[1] == REVERSE && i.vehicle_kmh > self.cal.stopped_kmh {
            self.rolling_back = true;
        } else if i.vehicle_kmh <= self.cal.stopped_kmh {
            self.rolling_back = false;
        }
        match i.selector {
            Selector::P | Selector::N => {
                let pre = if i.selector == Selector::P {
                    [0, 0]
                } else {
                    self.neutral_preselect(i, frac)
                };
                self.let_go_to_neutral(now, i, pre, refused);
                return;
            }
            Selector::R if self.gear != REVERSE && i.vehicle_kmh > self.cal.reverse_max_kmh => {
                // Reverse is refused while the car rolls faster than walking speed:
                // neutral (both clutches open) until it has slowed down; the even
                // shaft stays free for reverse.
                let pre = [self.neutral_preselect(i, frac)[0], 0];
                self.let_go_to_neutral(now, i, pre, refused);
                return;
            }
            Selector::R => {
                if self.gear != REVERSE {
                    // A forward clutch that carries torque is ramped out as for N, and
                    // reverse's clutch waits for it (the interlock).
                    self.start_release(now, i);
                    self.enter_neutral();
                    self.gear = REVERSE;
                }
            }
            Selector::D | Selector::M
                if self.rolling_back && i.vehicle_kmh > self.cal.reverse_max_kmh =>
            {
                // Still rolling backwards faster than walking speed: a forward gear is
                // refused as reverse is going forwards (neutral until it has slowed).
                self.let_go_to_neutral(now, i, [1, 0], refused);
                return;
            }
            Selector::D | Selector::M => {
                if self.gear == REVERSE {
                    // Reverse's clutch is ramped out as for N: opened at once under a
                    // full-throttle reverse launch, it dropped 745 Nm at the wheels in
                    // 20 ms (46 m/s^3).
                    self.start_release(now, i);
                }
                if self.gear == NEUTRAL || self.gear == REVERSE || self.guard_tripped {
                    self.start_engagement(i, frac);
                }
            }
        }
        self.guard_tripped = false;
        self.step_forward_or_reverse(now, i, frac, request);
    }

    /// In D, M or R, once the lever's position is dealt with: the safe state, an
    /// engagement, a shift or driving in the gear.
    fn step_forward_or_reverse(
        &mut self,
        now: Duration,
        i: &Inputs,
        frac: f64,
        request: Option<ShiftRequest>,
    ) {
        if !i.plant_ok {
            // Safe state: the clutches are normally open, so opening both is safe
            // whatever the plant does; the launch logic restarts when it is back.
            self.out.clutch = [ClutchCmd::Open; 2];
            self.shift = None;
            self.engage = None;
            self.release = None;
            self.locked = false;
            self.plant_lost = true;
            self.out.gear_target = self.gear;
            self.out.gear_actual = self.gear;
            self.out.phase = Phase::Idle;
            if request.is_some() {
                self.out.refused = Refusal::NoGear;
            }
            return;
        }
        if std::mem::take(&mut self.plant_lost) && self.gear != REVERSE {
            // Back from a loss, the clutches open: engage afresh for the road speed.
            self.start_engagement(i, frac);
        }
        if let (Selector::M, Some(r)) = (i.selector, request) {
            self.out.refused = self.manual_request(i, r);
        }
        if let Some(e) = self.engage {
            self.step_engage(now, i, frac, e);
            self.out.gear_actual = if self.engage.is_some() {
                NEUTRAL
            } else {
                self.gear
            };
            self.out.gear_target = self.gear;
            return;
        }
        if self.shift.is_some() && self.braking(i) && i.engine_rpm < self.cal.stall_guard_rpm {
            // Braked to a crawl in the middle of a (downshift's) shift: its end would
            // clamp the new gear at walking speed (1st at 4 km/h stalled the engine).
            // Only under the guard itself, not its look-ahead: braking from 6th, the
            // look-ahead cut the 3 -> 2 downshift short.
            self.shift = None;
            self.locked = false;
        }
        if let Some(s) = self.shift.take() {
            let to = s.route().to;
            self.shift = s.step(now, i, &self.cal, &mut self.out);
            if self.shift.is_none() {
                // The end phase is over: the new gear is in.
                self.gear = to;
                self.locked = true;
            }
        } else {
            self.step_drive(now, i, frac);
        }
        self.out.gear_actual = self.shift.map_or(self.gear, |s| s.route().from);
        self.out.gear_target = self.shift.map_or(self.gear, |s| s.route().to);
        self.out.phase = self.shift.map_or(Phase::Idle, |s| s.phase());
    }

    /// Neutral for P, N or a refused gear: the clutches that carried torque let go
    /// along the release, the shafts holding `preselect`.
    fn let_go_to_neutral(
        &mut self,
        now: Duration,
        i: &Inputs,
        preselect: [Gear; 2],
        refused: Refusal,
    ) {
        self.start_release(now, i);
        self.enter_neutral();
        self.out = Outputs {
            preselect,
            refused,
            ..Outputs::default()
        };
    }

    /// Both clutches open, no gear, no shift or engagement in progress.
    fn enter_neutral(&mut self) {
        self.shift = None;
        self.engage = None;
        self.torque_ramp = None;
        self.gear = NEUTRAL;
        self.locked = false;
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_util::rolling;
    use super::*;

    #[test]
    fn reverse_is_refused_above_walking_speed_and_taken_below() {
        let mut s = Strategy::default();
        let out = s.step(Duration::ZERO, &rolling(Selector::R, 30.0));
        assert_eq!(out.clutch, [ClutchCmd::Open; 2]);
        assert_eq!(out.preselect, [1, 0]);
        // 5 km/h is the limit itself: still taken.
        let out = s.step(Duration::from_millis(10), &rolling(Selector::R, 5.0));
        assert_eq!(out.preselect[1], REVERSE);
        assert_eq!(out.gear_actual, REVERSE);
    }

    #[test]
    fn park_frees_both_shafts_and_neutral_preselects_first_and_second() {
        let mut s = Strategy::default();
        let out = s.step(Duration::ZERO, &rolling(Selector::P, 0.0));
        assert_eq!((out.preselect, out.gear_actual), ([0, 0], NEUTRAL));
        let out = s.step(Duration::from_millis(10), &rolling(Selector::N, 0.0));
        assert_eq!((out.preselect, out.clutch), ([1, 2], [ClutchCmd::Open; 2]));
    }

    #[test]
    fn a_lost_plant_opens_both_clutches_and_refuses_requests() {
        let mut s = Strategy::default();
        let mut i = rolling(Selector::M, 30.0);
        i.plant_ok = false;
        i.shift_request = ShiftRequest::Up;
        let out = s.step(Duration::ZERO, &i);
        assert_eq!(out.clutch, [ClutchCmd::Open; 2]);
        assert_eq!(out.refused, Refusal::NoGear);
        assert_eq!((out.gear_actual, out.phase), (1, Phase::Idle));
    }
}
