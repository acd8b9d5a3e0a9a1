//! What a node reports outward besides frames, as quinn-proto's `poll()` returns
//! typed events: the binaries log them (and write them as JSON lines with
//! `--events`), tests read them instead of log text.
use crate::Timestamp;
use std::collections::VecDeque;
use std::time::Duration;

/// One event, stamped with the node's time.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub at: Timestamp,
    pub kind: EventKind,
}

/// The kinds of events. Names of messages, phases and reasons are the DBC's.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum EventKind {
    /// The first valid frame of a supervised message.
    LinkEstablished { message: &'static str },
    /// No valid frame of `message` for `timeout`; `reaction` says what the node does.
    LossDetected {
        message: &'static str,
        timeout: Duration,
        reaction: &'static str,
    },
    /// Valid frames in a row again after a loss.
    LossHealed {
        message: &'static str,
        reaction: &'static str,
    },
    /// A diagnostic trouble code became active.
    DtcRaised {
        code: u16,
        occurrences: u32,
        detail: String,
    },
    /// A diagnostic trouble code is no longer active (it stays stored).
    DtcHealed { code: u16 },
    /// The shift state (actual gear, target gear, phase) changed.
    PhaseChanged {
        gear_actual: u8,
        gear_target: u8,
        phase: &'static str,
    },
    /// A manual shift request was refused.
    ShiftRefused { reason: &'static str },
    /// A lever position came in one frame only (the next frame did not repeat it) and
    /// was not acted on: a forged or corrupted frame that passed the end-to-end check.
    LeverUnconfirmed { position: &'static str },
    /// A paddle request came in one frame only (the next frame did not repeat it) and
    /// was not acted on.
    ShiftRequestUnconfirmed { request: &'static str },
    /// A plant status frame passed the end-to-end check with speeds the gearbox or the
    /// engine cannot have (`detail` says which) and was not acted on.
    SpeedImplausible {
        message: &'static str,
        detail: String,
    },
    /// An actuator status frame passed the end-to-end check with a clamp force its
    /// motor angle cannot give (the plates not touching; `detail` says how) and was not
    /// acted on.
    ForceImplausible {
        message: &'static str,
        detail: String,
    },
    /// An actuator status frame said a clutch the TCU holds open clamps `force_n` [N]
    /// where the frame before had it released, and the next frame did not repeat it: it
    /// was not acted on (a forged frame that passed the end-to-end check would trip the
    /// interlock; a real clamp is taken at its second frame).
    ClampUnconfirmed { message: &'static str, force_n: f64 },
    /// An `ENG_Status` frame passed the end-to-end check with a torque too far from the
    /// frames around it for the engine (`detail` says how much) and was not acted on.
    TorqueImplausible { detail: String },
    /// A protected frame failed its end-to-end check and was dropped.
    E2eDropped {
        message: &'static str,
        verdict: &'static str,
    },
    /// The node could not encode one of its frames and sent a safe substitute or
    /// nothing; `detail` says which.
    EncodeFailed { detail: String },
    /// Events were dropped because nobody drained the queue.
    Overflow { dropped: u64 },
    /// A diagnostic ECUReset: `kind` "hard" (silent for `silence`, then a restart)
    /// or "soft" (restarted at once).
    EcuReset {
        kind: &'static str,
        silence: Duration,
    },
}

impl EventKind {
    /// The variant's name, as written in event logs.
    pub fn name(&self) -> &'static str {
        match self {
            EventKind::LinkEstablished { .. } => "LinkEstablished",
            EventKind::LossDetected { .. } => "LossDetected",
            EventKind::LossHealed { .. } => "LossHealed",
            EventKind::DtcRaised { .. } => "DtcRaised",
            EventKind::DtcHealed { .. } => "DtcHealed",
            EventKind::PhaseChanged { .. } => "PhaseChanged",
            EventKind::ShiftRefused { .. } => "ShiftRefused",
            EventKind::LeverUnconfirmed { .. } => "LeverUnconfirmed",
            EventKind::ShiftRequestUnconfirmed { .. } => "ShiftRequestUnconfirmed",
            EventKind::SpeedImplausible { .. } => "SpeedImplausible",
            EventKind::TorqueImplausible { .. } => "TorqueImplausible",
            EventKind::ForceImplausible { .. } => "ForceImplausible",
            EventKind::ClampUnconfirmed { .. } => "ClampUnconfirmed",
            EventKind::E2eDropped { .. } => "E2eDropped",
            EventKind::EncodeFailed { .. } => "EncodeFailed",
            EventKind::Overflow { .. } => "Overflow",
            EventKind::EcuReset { .. } => "EcuReset",
        }
    }

    /// Whether the event reports a fault (logged as a warning).
    pub fn is_fault(&self) -> bool {
        matches!(
            self,
            EventKind::LossDetected { .. }
                | EventKind::DtcRaised { .. }
                | EventKind::E2eDropped { .. }
                | EventKind::LeverUnconfirmed { .. }
                | EventKind::ShiftRequestUnconfirmed { .. }
                | EventKind::SpeedImplausible { .. }
                | EventKind::TorqueImplausible { .. }
                | EventKind::ForceImplausible { .. }
                | EventKind::ClampUnconfirmed { .. }
                | EventKind::EncodeFailed { .. }
                | EventKind::Overflow { .. }
        )
    }
}

/// A bounded queue of events.
///
/// A node that runs for hours in a test that never drains its events must not grow
/// without bound, and nothing may vanish silently: past [`EventQueue::CAPACITY`] the
/// newest events are counted, and the count comes out as one [`EventKind::Overflow`]
/// once there is room again.
#[derive(Debug, Clone, Default)]
pub struct EventQueue {
    queue: VecDeque<Event>,
    dropped: u64,
}

impl EventQueue {
    pub const CAPACITY: usize = 4096;

    pub fn push(&mut self, at: Timestamp, kind: EventKind) {
        if self.queue.len() >= Self::CAPACITY {
            self.dropped += 1;
            return;
        }
        self.queue.push_back(Event { at, kind });
    }

    pub fn pop(&mut self) -> Option<Event> {
        let e = self.queue.pop_front();
        if self.dropped > 0 && self.queue.len() < Self::CAPACITY / 2 {
            let at = e.as_ref().map_or(Timestamp::ZERO, |e| e.at);
            let dropped = std::mem::take(&mut self.dropped);
            self.queue.push_back(Event {
                at,
                kind: EventKind::Overflow { dropped },
            });
        }
        e
    }

    pub fn len(&self) -> usize {
        self.queue.len()
    }

    pub fn is_empty(&self) -> bool {
        self.queue.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_undrained_queue_stays_bounded_and_reports_what_it_dropped() {
        let mut q = EventQueue::default();
        let n = EventQueue::CAPACITY as u64 + 10;
        for k in 0..n {
            q.push(
                Duration::from_millis(k),
                EventKind::DtcHealed { code: k as u16 },
            );
        }
        assert_eq!(q.len(), EventQueue::CAPACITY);
        let mut seen = 0u64;
        let mut dropped = 0u64;
        while let Some(e) = q.pop() {
            match e.kind {
                EventKind::Overflow { dropped: d } => dropped += d,
                _ => seen += 1,
            }
        }
        assert_eq!((seen, dropped), (EventQueue::CAPACITY as u64, 10));
    }
}
