//! SocketCAN transport (vcan0 on a laptop or in CI, can0 on a bench) through the
//! socketcan crate's tokio socket.
use crate::{BusError, Frame, Transport};
use socketcan::EmbeddedFrame;

/// A raw CAN socket bound to one interface.
pub struct SocketCanTransport {
    sock: socketcan::tokio::CanSocket,
    iface: String,
    error_frames: u64,
}

/// Checks that an interface exists and is up, with an error that says how to fix it.
pub fn check_interface(iface: &str) -> Result<(), BusError> {
    let flags_path = format!("/sys/class/net/{iface}/flags");
    let create = if iface.starts_with("vcan") {
        format!(
            "create it with: sudo modprobe vcan && sudo ip link add dev {iface} type vcan && sudo ip link set up {iface}"
        )
    } else {
        format!("check the adapter, then: sudo ip link set {iface} type can bitrate 500000 && sudo ip link set up {iface}")
    };
    let flags = match std::fs::read_to_string(&flags_path) {
        Ok(s) => s,
        Err(_) => {
            return Err(BusError::Interface(format!(
                "CAN interface '{iface}' does not exist; {create}"
            )))
        }
    };
    let flags = u32::from_str_radix(flags.trim().trim_start_matches("0x"), 16).unwrap_or(0);
    const IFF_UP: u32 = 0x1;
    if flags & IFF_UP == 0 {
        return Err(BusError::Interface(format!(
            "CAN interface '{iface}' is down; bring it up with: sudo ip link set up {iface}"
        )));
    }
    Ok(())
}

impl SocketCanTransport {
    /// Opens a raw socket on `iface` after [`check_interface`].
    pub fn open(iface: &str) -> Result<Self, BusError> {
        check_interface(iface)?;
        let sock = socketcan::tokio::CanSocket::open(iface).map_err(|e| {
            BusError::Interface(format!("cannot open CAN interface '{iface}': {e}"))
        })?;
        Ok(SocketCanTransport {
            sock,
            iface: iface.to_string(),
            error_frames: 0,
        })
    }

    /// Error frames seen (and dropped) so far.
    pub fn error_frames(&self) -> u64 {
        self.error_frames
    }
}

impl Transport for SocketCanTransport {
    async fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        let out = if embedded_can::Frame::is_remote_frame(frame) {
            socketcan::CanFrame::new_remote(
                embedded_can::Frame::id(frame),
                embedded_can::Frame::dlc(frame),
            )
        } else {
            socketcan::CanFrame::new(
                embedded_can::Frame::id(frame),
                embedded_can::Frame::data(frame),
            )
        };
        let Some(out) = out else {
            return Err(BusError::Interface(format!(
                "frame {frame:?} cannot be sent as classic CAN"
            )));
        };
        self.sock
            .write_frame(out)
            .await
            .map_err(|source| BusError::Io {
                iface: self.iface.clone(),
                source,
            })
    }

    async fn recv(&mut self) -> Result<Frame, BusError> {
        loop {
            let f = self
                .sock
                .read_frame()
                .await
                .map_err(|source| BusError::Io {
                    iface: self.iface.clone(),
                    source,
                })?;
            if let socketcan::CanFrame::Error(e) = &f {
                self.error_frames += 1;
                tracing::debug!(iface = %self.iface, error = ?e.error_bits(), "dropped a CAN error frame");
                continue;
            }
            return Ok(Frame::from_frame(&f));
        }
    }

    fn name(&self) -> &str {
        &self.iface
    }
}
