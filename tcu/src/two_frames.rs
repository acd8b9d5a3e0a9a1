//! The driver's commands that are acted on only when two `DRV_Inputs` frames in a row
//! carry them: the lever position and the paddle request. E2E profile 1 lets about one
//! random frame in 256 × 15 / 2 through (8-bit CRC, counter window), and one such frame
//! acted on at once put the TCU in neutral at speed (a lever position) or shifted in M
//! (a paddle request the driver never made: in 4th at 60 % pedal one forged Down took
//! the car to 3rd, `sim/tests/forged_lever.rs`). A hand holds a lever position or a
//! paddle for many frames, so the real command is taken one frame, 10 ms, later; two
//! forged frames in a row that agree are about a 1 in 10^7 chance.

/// A command's raw value (DBC) acted on, and the one the last frame carried.
#[derive(Debug, Clone)]
pub struct TwoFrames {
    acted: u8,
    seen: Option<u8>,
}

/// What a frame's value comes to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Admitted {
    /// The value is acted on: the one acted on already, or a new one the frame before
    /// carried too.
    pub act: bool,
    /// A new value the frame before carried that this frame did not repeat: it came in
    /// one frame only and was never acted on.
    pub unconfirmed: Option<u8>,
}

impl TwoFrames {
    /// Acting on `acted` until two frames agree on another value.
    pub fn new(acted: u8) -> Self {
        TwoFrames { acted, seen: None }
    }

    /// The value acted on.
    pub fn acted(&self) -> u8 {
        self.acted
    }

    /// A frame E2E accepted carries `v`.
    pub fn admit(&mut self, v: u8) -> Admitted {
        let seen = self.seen.replace(v);
        let unconfirmed = seen.filter(|s| *s != v && *s != self.acted);
        let act = v == self.acted || seen == Some(v);
        if act {
            self.acted = v;
        }
        Admitted { act, unconfirmed }
    }

    /// The frames stopped (a loss): the next value is confirmed afresh, and one waiting
    /// for its confirmation came in one frame only.
    pub fn forget(&mut self) -> Option<u8> {
        self.seen.take().filter(|s| *s != self.acted)
    }

    /// A frame that is not acted on for another reason came between: a value waiting
    /// for its confirmation is not confirmed by the frame after it.
    pub fn skip(&mut self) {
        self.seen = None;
    }

    /// Acting on `v` from now on (a substitute value), with nothing waiting.
    pub fn set(&mut self, v: u8) {
        self.acted = v;
        self.seen = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_new_value_is_acted_on_at_its_second_frame() {
        let mut c = TwoFrames::new(0);
        let admitted = |act, unconfirmed| Admitted { act, unconfirmed };
        assert_eq!(c.admit(0), admitted(true, None));
        assert_eq!(c.admit(3), admitted(false, None));
        assert_eq!(c.admit(3), admitted(true, None));
        assert_eq!(c.acted(), 3);
        // One frame with 2 among 3s: never acted on, and reported once it is gone.
        assert_eq!(c.admit(2), admitted(false, None));
        assert_eq!(c.admit(3), admitted(true, Some(2)));
        // Two new values in a row, each once: the first is reported at the second.
        assert_eq!(c.admit(1), admitted(false, None));
        assert_eq!(c.admit(2), admitted(false, Some(1)));
        assert_eq!(c.admit(2), admitted(true, None));
        assert_eq!(c.acted(), 2);
    }

    #[test]
    fn a_loss_forgets_the_value_waiting_for_its_second_frame() {
        let mut c = TwoFrames::new(0);
        c.admit(3);
        assert_eq!(c.forget(), Some(3));
        assert!(!c.admit(3).act, "confirmed afresh after the loss");
        c.set(0);
        // Two frames that are not in a row do not confirm a value.
        c.admit(3);
        c.skip();
        assert!(!c.admit(3).act);
        c.set(0);
        assert_eq!(c.forget(), None);
        assert_eq!(c.acted(), 0);
    }
}
