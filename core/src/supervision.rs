//! Timeout monitoring of received messages, in multiples of their cycle time.
//!
//! Each monitored message has a [`RxMonitor`]: it turns `Lost` when no valid frame
//! arrived for `timeout`, and back to `Ok` after [`RECOVERY_FRAMES`] valid frames in a
//! row, so a sender that flickers does not toggle the reaction on every frame. The
//! owner asks for [`RxMonitor::deadline`] in its `poll_timeout`, so a loss is detected at
//! the exact instant rather than at the next cycle of the owner.
use crate::Timestamp;
use std::time::Duration;

/// Timeout in cycles of the monitored message. 2.5 cycles tolerates one lost or
/// late frame (jitter up to 1.5 cycles) and still detects a dead sender within three.
pub const TIMEOUT_CYCLES: f64 = 2.5;

/// Valid frames in a row that end a loss.
pub const RECOVERY_FRAMES: u32 = 3;

/// State of one monitored message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Link {
    /// No valid frame yet since start: not usable, but not a fault either.
    NeverSeen,
    Ok,
    Lost,
}

/// A change of [`Link`] state, for the owner to react to and log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transition {
    Established,
    Lost,
    Recovered,
}

/// Supervises one received message.
#[derive(Debug, Clone, Copy)]
pub struct RxMonitor {
    timeout: Duration,
    last_ok: Option<Timestamp>,
    link: Link,
    good_in_row: u32,
    losses: u64,
}

impl RxMonitor {
    /// A monitor for a message of `cycle`, timing out after [`TIMEOUT_CYCLES`] cycles.
    pub fn for_cycle(cycle: Duration) -> Self {
        RxMonitor::new(cycle.mul_f64(TIMEOUT_CYCLES))
    }

    pub fn new(timeout: Duration) -> Self {
        RxMonitor {
            timeout,
            last_ok: None,
            link: Link::NeverSeen,
            good_in_row: 0,
            losses: 0,
        }
    }

    pub fn link(&self) -> Link {
        self.link
    }

    pub fn is_ok(&self) -> bool {
        self.link == Link::Ok
    }

    /// Times the message was lost so far.
    pub fn losses(&self) -> u64 {
        self.losses
    }

    pub fn timeout(&self) -> Duration {
        self.timeout
    }

    /// A valid frame arrived at `now`.
    pub fn frame_ok(&mut self, now: Timestamp) -> Option<Transition> {
        let in_time = self
            .last_ok
            .is_some_and(|t| now.saturating_sub(t) <= self.timeout);
        self.good_in_row = if in_time { self.good_in_row + 1 } else { 1 };
        self.last_ok = Some(now);
        match self.link {
            Link::NeverSeen => {
                self.link = Link::Ok;
                Some(Transition::Established)
            }
            Link::Lost if self.good_in_row >= RECOVERY_FRAMES => {
                self.link = Link::Ok;
                Some(Transition::Recovered)
            }
            _ => None,
        }
    }

    /// Time has reached `now`: detects a loss.
    pub fn poll(&mut self, now: Timestamp) -> Option<Transition> {
        match (self.link, self.deadline()) {
            (Link::Ok, Some(d)) if now >= d => {
                self.link = Link::Lost;
                self.good_in_row = 0;
                self.losses += 1;
                Some(Transition::Lost)
            }
            _ => None,
        }
    }

    /// When the message will count as lost if nothing arrives, while it is `Ok`.
    pub fn deadline(&self) -> Option<Timestamp> {
        match self.link {
            Link::Ok => self.last_ok.map(|t| t + self.timeout),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn lost_after_two_and_a_half_cycles_and_back_after_three_frames() {
        let mut m = RxMonitor::for_cycle(10 * MS);
        assert_eq!(m.link(), Link::NeverSeen);
        assert_eq!(m.poll(100 * MS), None, "never seen is not a loss");
        assert_eq!(m.frame_ok(100 * MS), Some(Transition::Established));
        assert_eq!(m.deadline(), Some(125 * MS));
        assert_eq!(m.poll(124 * MS), None);
        assert_eq!(m.poll(125 * MS), Some(Transition::Lost));
        assert_eq!(m.poll(500 * MS), None, "a loss is reported once");
        assert_eq!(m.frame_ok(600 * MS), None);
        assert_eq!(m.frame_ok(610 * MS), None);
        assert_eq!(m.frame_ok(620 * MS), Some(Transition::Recovered));
        assert_eq!(m.losses(), 1);
    }

    #[test]
    fn recovery_needs_frames_in_a_row() {
        let mut m = RxMonitor::for_cycle(10 * MS);
        m.frame_ok(Duration::ZERO);
        m.poll(30 * MS);
        m.frame_ok(100 * MS);
        m.frame_ok(110 * MS);
        // 40 ms silence: the count restarts.
        assert_eq!(m.frame_ok(150 * MS), None);
        assert_eq!(m.frame_ok(160 * MS), None);
        assert_eq!(m.frame_ok(170 * MS), Some(Transition::Recovered));
    }
}
