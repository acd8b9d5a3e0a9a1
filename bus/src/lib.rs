//! Everything between a sans-IO core and a CAN bus.
//!
//! The TCU and the plant are deterministic state machines ([`Node`]): fed with the
//! current time and received frames, they return the frames to send. This crate holds
//! what they need around them and nothing about transmissions:
//!
//! - [`Frame`]: a classic CAN frame implementing `embedded_can::Frame`;
//! - [`Transport`]: the one small trait over which frames travel, with two
//!   implementations, [`socketcan::SocketCanTransport`] (a real interface such as vcan0
//!   or can0) and [`inproc::InProcessBus`] (unit tests and single-process runs);
//! - [`run`]: the real-time loop of a binary (node + transport + clock + shutdown) and
//!   the lockstep loop that steps several nodes in virtual time over the in-process bus;
//! - [`candump`]: the candump `-l` log format, which `cantools decode` and candump's
//!   own tools read.
#![forbid(unsafe_code)]

pub mod candump;
mod frame;
pub use frame::extended_id;
pub mod inproc;
pub mod run;
pub mod shell;
#[cfg(feature = "socketcan")]
pub mod socketcan;
pub mod supervision;

pub use frame::Frame;

use std::time::Duration;

/// Time since the start of a run. Cores get it as an argument and never read a clock.
pub type Timestamp = Duration;

/// A sans-IO CAN node, in the shape of quinn-proto's `Connection`.
///
/// The caller owns time and I/O: it passes every received frame to
/// [`handle_frame`](Node::handle_frame), calls [`handle_timeout`](Node::handle_timeout)
/// once [`poll_timeout`](Node::poll_timeout) has passed, and after either drains
/// [`poll_transmit`](Node::poll_transmit) onto the bus.
pub trait Node {
    /// A frame arrived at `now`. Frames of unknown IDs or with bad contents are
    /// counted or ignored by the node, never a panic.
    fn handle_frame(&mut self, now: Timestamp, frame: &Frame);
    /// Time has advanced to `now` (at or after the last `poll_timeout`).
    fn handle_timeout(&mut self, now: Timestamp);
    /// The next frame to put on the bus, if any.
    fn poll_transmit(&mut self) -> Option<Frame>;
    /// When the node next needs `handle_timeout`.
    fn poll_timeout(&self) -> Option<Timestamp>;
}

/// Errors of a transport.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The interface does not exist or is down; the message says how to fix it.
    #[error("{0}")]
    Interface(String),
    /// An I/O error on an open interface (for example the link went down).
    #[error("CAN I/O error on {iface}: {source}")]
    Io {
        iface: String,
        #[source]
        source: std::io::Error,
    },
    /// The in-process bus has no other end any more.
    #[error("the in-process bus was closed")]
    Closed,
}

/// The one trait over which frames travel.
#[allow(async_fn_in_trait)]
pub trait Transport {
    /// Queues a frame for the bus.
    async fn send(&mut self, frame: &Frame) -> Result<(), BusError>;
    /// Waits for the next frame from another node. Error frames of the medium are
    /// not frames of the matrix: transports drop them (and log them at debug level).
    async fn recv(&mut self) -> Result<Frame, BusError>;
    /// A name for logs ("vcan0", "in-process").
    fn name(&self) -> &str;
}
