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
