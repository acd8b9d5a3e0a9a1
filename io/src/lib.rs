//! Everything between a sans-IO node and a CAN bus.
//!
//! The TCU and the plant are [`dct_core::Node`]s: fed with time and frames, they
//! return frames and events and never touch a socket or a clock. This crate is the
//! other side, the thin layer the binaries are made of:
//!
//! - [`Transport`]: the one small trait over which frames travel, with two
//!   implementations, [`socketcan::SocketCanTransport`] (a real interface such as vcan0
//!   or can0), [`udp_multicast::UdpMulticastTransport`] (python-can's `udp_multicast`
//!   bus, no kernel CAN needed) and [`inproc::InProcessBus`] (unit tests and
//!   single-process runs);
//! - [`run`]: the real-time loop of a binary (node + transport + clock + shutdown) and
//!   the lockstep loop that takes its time from the driver's `SIM_Step` frames;
//! - [`inproc::Lockstep`]: several nodes stepped in virtual time in one process;
//! - [`lockstep`]: the lockstep protocol's frames, from the DBC;
//! - [`candump`]: the candump `-l` log format, which `cantools decode` and candump's
//!   own tools read;
//! - [`shell`]: logging, signals, events and serving a node on an interface.
#![forbid(unsafe_code)]

pub mod candump;
pub mod inproc;
#[cfg(feature = "socketcan")]
pub mod kernel_isotp;
pub mod lockstep;
pub mod run;
pub mod shell;
#[cfg(feature = "socketcan")]
pub mod socketcan;
#[cfg(feature = "udp_multicast")]
pub mod udp_multicast;
mod wake;

pub use dct_core::{Frame, Node, Timestamp};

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
