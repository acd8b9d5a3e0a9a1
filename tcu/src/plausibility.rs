//! Plausibility of the engaged gears the plant reports (`DCT_OddGearEngaged`,
//! `DCT_EvenGearEngaged`) against the TCU's own gear commands.
//!
//! A synchroniser only ever engages the gear its shaft was last commanded to, so a
//! reported gear is explained by one of: no change (the gear already accepted), a
//! synchroniser leaving its gear (none) for another gear or neutral the TCU commanded,
//! or a gear the TCU sent in `TCU_GearCmd` shortly before. Anything else is not a
//! synchroniser move but a wrong report, and the TCU keeps its own view of the shaft
//! instead of following it.
//!
//! A gear that leaves without a command (it jumps out) is possible, but it stays out: a
//! neutral no command explains is taken when the next report repeats it. One forged
//! `DCT_Status` that passed E2E with the engaged gear out made the TCU open the clutch
//! holding 2nd for a cycle (2801 N where it held 3000 N, `sim/tests/forged_status.rs`).
use crate::strategy::Gear;
use dct_core::Timestamp;
use std::time::Duration;

/// How long after the TCU last sent a gear a report of it is still explained: the
/// plant may engage the gear just before it hears the next command (one `TCU_GearCmd`
/// cycle, 20 ms), its report takes one `DCT_Status` cycle (10 ms), and a busy bus or
/// a loaded host adds some; 250 ms covers that several times over, and a forged gear
/// the TCU did command within it is harmless (the TCU wanted that gear).
pub const COMMAND_WINDOW: Duration = Duration::from_millis(250);

/// What became of one shaft's report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Taken as the shaft's engaged gear.
    Plausible(Gear),
    /// Not explained by the TCU's commands: ignored, the accepted gear (held) stays.
    Implausible { reported: Gear, held: Gear },
}

impl Verdict {
    /// The gear the TCU goes on with.
    pub fn gear(self) -> Gear {
        match self {
            Verdict::Plausible(g) => g,
            Verdict::Implausible { held, .. } => held,
        }
    }
}

/// The check for both shafts (odd, even).
#[derive(Debug, Clone, Default)]
pub struct GearCheck {
    /// Last gear accepted per shaft; `None` before the first report and after the
    /// plant's status was lost (a restarted plant may hold any gear: its first report
    /// is taken as it is, as it is after the TCU's own start).
    accepted: [Option<Gear>; 2],
    /// When the TCU last sent each gear (index: the gear, 0..=7) per shaft.
    sent_at: [[Option<Timestamp>; 8]; 2],
    /// The shaft's last report was a neutral no command explained (not taken yet).
    neutral_pending: [bool; 2],
}

impl GearCheck {
    /// The preselection the TCU has just sent in `TCU_GearCmd`.
    pub fn sent(&mut self, now: Timestamp, preselect: [Gear; 2]) {
        for (k, g) in preselect.into_iter().enumerate() {
            if let Some(slot) = self.sent_at[k].get_mut(usize::from(g)) {
                *slot = Some(now);
            }
        }
    }

    /// Forgets the accepted gears (the plant's status was lost).
    pub fn forget(&mut self) {
        self.accepted = [None; 2];
        self.neutral_pending = [false; 2];
    }

    /// Whether the TCU sent shaft `k` anything but `held` (another gear, or neutral)
    /// within [`COMMAND_WINDOW`] before `now`: a reason for the synchroniser to leave.
    fn left_on_command(&self, k: usize, held: Gear, now: Timestamp) -> bool {
        self.sent_at[k].iter().enumerate().any(|(g, t)| {
            g != usize::from(held) && t.is_some_and(|t| now.saturating_sub(t) <= COMMAND_WINDOW)
        })
    }

    /// Judges one report of both shafts and updates the accepted gears.
    pub fn check(&mut self, now: Timestamp, reported: [Gear; 2]) -> [Verdict; 2] {
        let mut out = [Verdict::Plausible(0); 2];
        for k in 0..2 {
            let r = reported[k];
            let recently_sent = self.sent_at[k]
                .get(usize::from(r))
                .copied()
                .flatten()
                .is_some_and(|t| now.saturating_sub(t) <= COMMAND_WINDOW);
            let pending = std::mem::take(&mut self.neutral_pending[k]);
            out[k] = match self.accepted[k] {
                Some(held) if r != held && r != 0 && !recently_sent => {
                    Verdict::Implausible { reported: r, held }
                }
                Some(held)
                    if r == 0 && held != 0 && !pending && !self.left_on_command(k, held, now) =>
                {
                    self.neutral_pending[k] = true;
                    Verdict::Implausible { reported: r, held }
                }
                _ => {
                    self.accepted[k] = Some(r);
                    Verdict::Plausible(r)
                }
            };
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    fn started(engaged: [Gear; 2]) -> GearCheck {
        let mut c = GearCheck::default();
        c.sent(Duration::ZERO, [1, 2]);
        assert_eq!(
            c.check(10 * MS, engaged),
            [
                Verdict::Plausible(engaged[0]),
                Verdict::Plausible(engaged[1])
            ]
        );
        c
    }

    #[test]
    fn the_first_report_is_taken_as_it_is() {
        // Even a gear never commanded: the TCU has just started, the plant holds it.
        started([3, 4]);
    }

    #[test]
    fn a_synchroniser_move_to_the_commanded_gear_is_plausible() {
        let mut c = started([3, 2]);
        // 2 -> 4 on the even shaft: out of gear, then into the commanded one.
        c.sent(20 * MS, [3, 4]);
        assert_eq!(c.check(80 * MS, [3, 0])[1], Verdict::Plausible(0));
        assert_eq!(c.check(230 * MS, [3, 4])[1], Verdict::Plausible(4));
        // The command moved on (4 -> 6) as the plant engaged 4: still explained.
        c.sent(240 * MS, [3, 6]);
        assert_eq!(c.check(250 * MS, [3, 4])[1], Verdict::Plausible(4));
    }

    #[test]
    fn a_gear_never_commanded_is_implausible_and_the_held_gear_stays() {
        let mut c = started([3, 4]);
        // 1 was last sent at 0 ms, beyond the window at 300 ms.
        c.sent(300 * MS, [3, 4]);
        let v = c.check(310 * MS, [1, 4]);
        assert_eq!(
            v[0],
            Verdict::Implausible {
                reported: 1,
                held: 3
            }
        );
        assert_eq!(v[0].gear(), 3);
        assert_eq!(v[1], Verdict::Plausible(4));
        // Still 3 next time, and a plausible report of 3 is accepted again.
        assert_eq!(c.check(320 * MS, [5, 4])[0].gear(), 3);
        assert_eq!(c.check(330 * MS, [3, 4])[0], Verdict::Plausible(3));
    }

    #[test]
    fn a_gear_commanded_long_ago_no_longer_explains_a_report() {
        let mut c = started([1, 2]);
        c.sent(20 * MS, [3, 2]);
        assert_eq!(c.check(200 * MS, [3, 2])[0], Verdict::Plausible(3));
        // 1 was last sent at 0 ms: 1 s later it explains nothing.
        c.sent(1000 * MS, [3, 2]);
        assert_eq!(
            c.check(1000 * MS, [1, 2])[0],
            Verdict::Implausible {
                reported: 1,
                held: 3
            }
        );
        // Just inside the window it would have been plausible.
        let mut c = started([1, 2]);
        c.sent(20 * MS, [3, 2]);
        assert_eq!(c.check(100 * MS, [3, 2])[0], Verdict::Plausible(3));
        assert_eq!(c.check(250 * MS, [1, 2])[0], Verdict::Plausible(1));
    }

    #[test]
    fn neutral_is_plausible_on_command_or_twice_in_a_row_and_a_loss_forgets() {
        let mut c = started([1, 2]);
        // 1 and 2 sent at 0 ms; neutral on both at 20 ms: the synchronisers leave.
        c.sent(20 * MS, [0, 0]);
        assert_eq!(c.check(30 * MS, [0, 0]), [Verdict::Plausible(0); 2]);
        c.sent(40 * MS, [1, 2]);
        assert_eq!(
            c.check(50 * MS, [1, 2]),
            [Verdict::Plausible(1), Verdict::Plausible(2)]
        );
        // 300 ms on, still commanded 1 and 2 (the neutral command is beyond the window):
        // one report of the even shaft in neutral is held, a second one is taken.
        c.sent(300 * MS, [1, 2]);
        let v = c.check(310 * MS, [1, 0]);
        assert_eq!(v[0], Verdict::Plausible(1));
        assert_eq!(
            v[1],
            Verdict::Implausible {
                reported: 0,
                held: 2
            }
        );
        assert_eq!(
            c.check(320 * MS, [1, 2])[1],
            Verdict::Plausible(2),
            "one frame only"
        );
        assert_eq!(c.check(330 * MS, [1, 0])[1].gear(), 2);
        assert_eq!(
            c.check(340 * MS, [1, 0])[1],
            Verdict::Plausible(0),
            "it jumped out"
        );
        assert_eq!(c.check(350 * MS, [1, 0])[1], Verdict::Plausible(0));
        c.check(360 * MS, [1, 2]);
        c.forget();
        // A restarted plant: whatever it reports first.
        assert_eq!(
            c.check(5000 * MS, [5, 6]),
            [Verdict::Plausible(5), Verdict::Plausible(6)]
        );
    }

    #[test]
    fn values_outside_the_tables_are_implausible() {
        let mut c = started([3, 4]);
        // 3 bits give 0..7 on both shafts; the odd table has no 7, never sent.
        assert_eq!(
            c.check(30 * MS, [7, 4])[0],
            Verdict::Implausible {
                reported: 7,
                held: 3
            }
        );
    }
}
