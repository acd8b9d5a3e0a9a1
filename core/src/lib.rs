//! The sans-IO foundation of the TCU and the plant.
//!
//! A node is a deterministic state machine fed with time and frames that returns
//! frames (and events), in the shape of quinn-proto's `Connection`: inputs through
//! `handle_*(now, ..)`, outputs through `poll_*`. This crate holds what every node
//! needs for that and nothing else: no sockets, threads, clocks, runtime or logging,
//! so a core can be stepped in lockstep, tested without a bus and fuzzed.
//!
//! - [`Frame`]: a classic CAN frame implementing `embedded_can::Frame`;
//! - [`Node`]: the contract between a core and whatever drives it;
//! - [`timer::TimerTable`]: named deadlines of a node's cyclic work;
//! - [`supervision::RxMonitor`]: timeout supervision of received messages;
//! - [`event::Event`]: what a node reports outward besides frames.
//!
//! The I/O side (run loops, SocketCAN, the in-process bus, candump logs, the process
//! shell) is the `dct-io` crate.
#![forbid(unsafe_code)]

pub mod event;
mod frame;
pub mod supervision;
pub mod timer;

pub use event::{Event, EventKind, EventQueue};
pub use frame::{extended_id, format_frame, push_frame, Frame};

use std::time::Duration;

/// Time since the start of a run. Cores get it as an argument and never read a clock.
pub type Timestamp = Duration;

/// A sans-IO CAN node.
///
/// The caller owns time and I/O. The contract, on both sides:
///
/// - The caller MUST pass every received frame to [`handle_frame`](Node::handle_frame)
///   with a `now` that never goes back, and MUST call
///   [`handle_timeout`](Node::handle_timeout) once the instant returned by
///   [`poll_timeout`](Node::poll_timeout) is reached (at that instant in virtual time,
///   as soon as it can in real time).
/// - After any `handle_*` call the caller MUST drain
///   [`poll_transmit`](Node::poll_transmit) onto the bus until it returns `None`, and
///   SHOULD drain [`poll_event`](Node::poll_event).
/// - A node MUST NOT panic on any frame: unknown IDs and bad contents are counted or
///   ignored.
/// - After `handle_timeout(now)`, `poll_timeout()` MUST return `None` or an instant
///   later than `now`: the node handles everything that was due, so a caller that
///   loops "while due, handle" terminates.
/// - A node MUST NOT read a clock or do I/O: given the same calls it returns the same
///   frames, byte for byte.
pub trait Node {
    /// A frame arrived at `now`.
    fn handle_frame(&mut self, now: Timestamp, frame: &Frame);
    /// Time has advanced to `now` (at or after the last `poll_timeout`).
    fn handle_timeout(&mut self, now: Timestamp);
    /// The next frame to put on the bus, if any.
    fn poll_transmit(&mut self) -> Option<Frame>;
    /// When the node next needs `handle_timeout`.
    fn poll_timeout(&self) -> Option<Timestamp>;
    /// The next thing the node did that is worth reporting (a loss, a DTC, a phase
    /// change), oldest first. Nodes without events return `None`.
    fn poll_event(&mut self) -> Option<Event> {
        None
    }
}

/// Checks the deadline rule of [`Node`] after a `handle_timeout(now)`: the next
/// deadline must lie after `now`. For tests and for callers that want to report a
/// node that breaks the contract instead of looping on it.
pub fn deadline_moved_past(node: &impl Node, now: Timestamp) -> bool {
    node.poll_timeout().is_none_or(|t| t > now)
}
