//! Which gear comes next: the schedule in D, the lug guard in M, the preselection.
use super::shift::{Route, Shift};
use super::{clutch_of, Gear, Inputs, Selector, Strategy};
use std::time::Duration;

impl Strategy {
    /// Engine speed [rpm] in gear `to` at the current road speed, from the speed of
    /// the current gear's input shaft.
    pub(super) fn rpm_in(&self, i: &Inputs, to: Gear) -> f64 {
        let (Some(k), Some(from), Some(to)) = (
            clutch_of(self.gear),
            usize::from(self.gear).checked_sub(1),
            usize::from(to).checked_sub(1),
        ) else {
            return 0.0;
        };
        let r = &self.cal.overall_ratio;
        match (r.get(from), r.get(to)) {
            (Some(a), Some(b)) if *a > 0.0 => i.input_rpm[k] * b / a,
            _ => 0.0,
        }
    }

    /// The gear the TCU wants next: the schedule's in D (an over-revving downshift is
    /// never due), the accepted request, the limiter's or the lug guard's in M.
    pub(super) fn due(&self, i: &Inputs, frac: f64) -> Option<Gear> {
        let g = self.gear;
        if !(1..=6).contains(&g) {
            return None;
        }
        let down_ok = |to: Gear| self.rpm_in(i, to) <= self.cal.max_rpm_after_downshift;
        if i.selector == Selector::M {
            if self.manual_target.is_some() {
                return self.manual_target;
            }
            if g < 6 && self.locked && i.engine_rpm > self.cal.manual_max_rpm {
                return Some(g + 1); // at the limiter
            }
            let lugging = g > 1 && self.locked && i.engine_rpm < self.cal.manual_min_rpm;
            return (lugging && down_ok(g - 1)).then(|| g - 1);
        }
        let sch = &self.cal.schedule;
        if sch.up_at(g, frac).is_some_and(|up| i.vehicle_kmh > up) {
            return Some(g + 1);
        }
        // Braking counts as coasting: a touch of throttle with the brake down made a
        // power downshift into 1st at 12 km/h, which clamped at 4 km/h and stalled
        // the engine.
        let coast = i.throttle_pct <= self.cal.power_downshift_throttle_pct || self.braking(i);
        if sch.down_at(g, frac).is_some_and(|d| i.vehicle_kmh < d)
            && down_ok(g - 1)
            && !(coast && self.rpm_in(i, g - 1) < self.cal.coast_down_min_rpm)
        {
            return Some(g - 1);
        }
        None
    }

    /// What the idle shaft should hold next to `gear` (forward gears).
    pub(super) fn preselect_next(&mut self, i: &Inputs, frac: f64) -> Gear {
        let g = self.gear;
        if let Some(t) = self.due(i, frac) {
            return t;
        }
        let sch = &self.cal.schedule;
        let (Some(up), Some(down)) = (sch.up_at(g, frac), sch.down_at(g, frac)) else {
            return if g <= 1 { 2 } else { g - 1 };
        };
        // Where the speed sits between the lines, with a little hysteresis so the
        // synchroniser does not hunt.
        let p = (i.vehicle_kmh - down) / (up - down).max(self.cal.preselect_min_band_kmh);
        let f = self.cal.preselect_down_fraction;
        if self.pre_down && p > f + self.cal.preselect_hysteresis {
            self.pre_down = false;
        } else if !self.pre_down && p < f - self.cal.preselect_hysteresis {
            self.pre_down = true;
        }
        if self.pre_down {
            g - 1
        } else {
            g + 1
        }
    }

    /// Starts the shift that is due once its gear is preselected.
    pub(super) fn plan_shift(&mut self, now: Duration, i: &Inputs, frac: f64) {
        if !i.driver_ok {
            return;
        }
        let g = self.gear;
        let Some(to) = self.due(i, frac) else { return };
        let (Some(k), Some(kn)) = (clutch_of(g), clutch_of(to)) else {
            return;
        };
        if i.engaged[kn] != to {
            return; // wait for the synchroniser
        }
        if self.manual_target == Some(to) {
            self.manual_target = None;
        }
        self.shift = Some(Shift::start(
            Route {
                from: g,
                to,
                off: k,
                on: kn,
            },
            now,
            i,
            &self.cal,
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_util::rolling;
    use super::super::Calibration;
    use super::*;

    /// Locked in `gear` in D, its input shaft at `rpm`, at `kmh`.
    fn in_gear(gear: Gear, rpm: f64, kmh: f64) -> (Strategy, Inputs) {
        let s = Strategy {
            gear,
            locked: true,
            ..Strategy::default()
        };
        let mut i = rolling(Selector::D, kmh);
        i.input_rpm = [rpm, rpm];
        i.engine_rpm = rpm;
        (s, i)
    }

    #[test]
    fn the_engine_speed_in_another_gear_follows_the_overall_ratios() {
        let (s, i) = in_gear(3, 2000.0, 40.0);
        let r = Calibration::default().overall_ratio;
        assert_eq!(s.rpm_in(&i, 4), 2000.0 * r[3] / r[2]);
        assert!((s.rpm_in(&i, 2) - 2000.0 * r[1] / r[2]).abs() < 1e-9);
        // 3rd -> 2nd of the 6DCT250 raises the engine speed by 51 %.
        assert!((s.rpm_in(&i, 2) / 2000.0 - 1.513).abs() < 1e-3);
        assert_eq!(s.rpm_in(&i, 0), 0.0);
    }

    #[test]
    fn the_schedule_makes_an_upshift_due_above_its_line() {
        // 1 -> 2 at 0 % throttle: 15 km/h.
        let (s, i) = in_gear(1, 2000.0, 15.0);
        assert_eq!(s.due(&i, 0.0), None);
        let (s, i) = in_gear(1, 2000.0, 15.1);
        assert_eq!(s.due(&i, 0.0), Some(2));
    }

    #[test]
    fn a_coast_downshift_is_skipped_when_the_engine_would_turn_too_slowly() {
        // 3 -> 2 below 20 km/h at 0 % throttle; 2nd would turn 1.51 times faster.
        let (s, i) = in_gear(3, 700.0, 19.0);
        assert!((s.rpm_in(&i, 2) - 1058.9).abs() < 0.1);
        assert_eq!(s.due(&i, 0.0), None);
        let (s, i) = in_gear(3, 850.0, 19.0);
        assert!((s.rpm_in(&i, 2) - 1285.8).abs() < 0.1);
        assert_eq!(s.due(&i, 0.0), Some(2));
    }

    #[test]
    fn the_lug_guard_downshifts_in_m_below_1000_rpm() {
        let (s, mut i) = in_gear(3, 999.0, 30.0);
        i.selector = Selector::M;
        assert_eq!(s.due(&i, 0.0), Some(2));
        i.engine_rpm = 1000.0;
        assert_eq!(s.due(&i, 0.0), None);
    }

    #[test]
    fn the_preselection_switches_with_hysteresis() {
        // 3rd at 0 %: down line 20, up line 42 km/h; down below 0.25 of the band
        // (25.5 km/h), up again above 0.35 (27.7 km/h).
        let (mut s, mut i) = in_gear(3, 2000.0, 26.0);
        let mut at = |kmh: f64| {
            i.vehicle_kmh = kmh;
            s.preselect_next(&i, 0.0)
        };
        assert_eq!(at(26.0), 4);
        assert_eq!(at(25.4), 2);
        assert_eq!(at(27.6), 2);
        assert_eq!(at(27.8), 4);
    }
}
