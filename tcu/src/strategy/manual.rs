//! Manual Up/Down requests in M: taken, or refused with the reason.
use super::{Inputs, Refusal, ShiftRequest, Strategy};

impl Strategy {
    /// A manual Up or Down request in M: accepted (the target is preselected and the
    /// shift starts once its synchroniser is in) or refused with the reason.
    pub(super) fn manual_request(&mut self, i: &Inputs, r: ShiftRequest) -> Refusal {
        if self.shift.is_some() || self.manual_target.is_some() {
            return Refusal::ShiftInProgress;
        }
        let g = self.gear;
        let to = match r {
            ShiftRequest::Up => g + 1,
            ShiftRequest::Down => g.saturating_sub(1),
            ShiftRequest::None => return self.out.refused,
        };
        if !(1..=6).contains(&g) || !(1..=6).contains(&to) {
            return Refusal::NoGear;
        }
        let rpm = self.rpm_in(i, to);
        if to > g && rpm < self.cal.min_rpm_after_upshift {
            return Refusal::Lug;
        }
        if to < g && rpm > self.cal.max_rpm_after_downshift {
            return Refusal::OverRev;
        }
        self.manual_target = Some(to);
        Refusal::None
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_util::rolling;
    use super::super::{Gear, Selector};
    use super::*;

    /// In M, locked in `gear`, both input shafts at `rpm`.
    fn in_m(gear: Gear, rpm: f64) -> (Strategy, Inputs) {
        let s = Strategy {
            gear,
            locked: true,
            ..Strategy::default()
        };
        let mut i = rolling(Selector::M, 50.0);
        i.input_rpm = [rpm, rpm];
        (s, i)
    }

    #[test]
    fn an_upshift_that_would_lug_the_engine_is_refused() {
        // 2nd -> 3rd of the vehicle profile's gearbox: the engine speed times 0.661.
        let (mut s, i) = in_m(2, 1600.0);
        assert_eq!(s.manual_request(&i, ShiftRequest::Up), Refusal::Lug);
        let (mut s, i) = in_m(2, 1700.0);
        assert_eq!(s.manual_request(&i, ShiftRequest::Up), Refusal::None);
        assert_eq!(s.manual_target, Some(3));
        // One request at a time.
        assert_eq!(
            s.manual_request(&i, ShiftRequest::Down),
            Refusal::ShiftInProgress
        );
    }

    #[test]
    fn a_downshift_that_would_over_rev_the_engine_is_refused() {
        // 3rd -> 2nd: times 1.513; 6000 rpm is the limit.
        let (mut s, i) = in_m(3, 4000.0);
        assert_eq!(s.manual_request(&i, ShiftRequest::Down), Refusal::OverRev);
        let (mut s, i) = in_m(3, 3900.0);
        assert_eq!(s.manual_request(&i, ShiftRequest::Down), Refusal::None);
        assert_eq!(s.manual_target, Some(2));
    }

    #[test]
    fn there_is_no_gear_above_sixth_or_below_first() {
        let (mut s, i) = in_m(6, 3000.0);
        assert_eq!(s.manual_request(&i, ShiftRequest::Up), Refusal::NoGear);
        let (mut s, i) = in_m(1, 3000.0);
        assert_eq!(s.manual_request(&i, ShiftRequest::Down), Refusal::NoGear);
    }
}
