//! The Linux kernel's ISO-TP (ISO 15765-2, module `can-isotp`) through the
//! socketcan-isotp crate: one socket per address pair, whole messages in and out;
//! the kernel sends the flow control, the consecutive frames and the padding, and
//! keeps N_Bs/N_Cr. The TCU uses it for its diagnostics on a SocketCAN interface.
use crate::BusError;
use socketcan_isotp::{
    FlowControlOptions, IsoTpBehaviour, IsoTpOptions, IsoTpSocket, LinkLayerOptions, StandardId,
};
use std::time::Duration;
use tokio::io::unix::AsyncFd;

/// How the socket pads and paces, as the core's own ISO-TP does (crate isotp's
/// defaults): frames padded to 8 bytes with 0xCC, the kernel's default pad byte; in
/// its flow control, all consecutive frames in one block (BS 0) with no gap (STmin 0).
#[derive(Debug, Clone, Copy)]
pub struct Options {
    pub padding: Option<u8>,
    pub block_size: u8,
    pub st_min: u8,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            padding: Some(0xCC),
            block_size: 0,
            st_min: 0,
        }
    }
}

/// A non-blocking kernel ISO-TP socket on the tokio reactor.
pub struct KernelIsoTp {
    sock: AsyncFd<IsoTpSocket>,
    iface: String,
}

impl KernelIsoTp {
    /// Receives on `rx_id`, sends (data, and flow control as a receiver) on `tx_id`,
    /// both 11-bit. The error says what to load when the kernel lacks the module.
    pub fn open(iface: &str, rx_id: u16, tx_id: u16, opts: Options) -> Result<Self, BusError> {
        crate::socketcan::check_interface(iface)?;
        let id = |raw: u16| {
            StandardId::new(raw)
                .ok_or_else(|| BusError::Interface(format!("0x{raw:X} is not an 11-bit CAN ID")))
        };
        let mut flags = IsoTpBehaviour::empty();
        if opts.padding.is_some() {
            flags |= IsoTpBehaviour::CAN_ISOTP_TX_PADDING;
        }
        let pad = opts.padding.unwrap_or(0xCC);
        let isotp = IsoTpOptions::new(flags, Duration::ZERO, 0, pad, pad, 0)
            .map_err(|e| BusError::Interface(format!("ISO-TP options: {e}")))?;
        let sock = IsoTpSocket::open_with_opts(
            iface,
            id(rx_id)?,
            id(tx_id)?,
            Some(isotp),
            Some(FlowControlOptions::new(opts.block_size, opts.st_min, 0)),
            Some(LinkLayerOptions::default()),
        )
        .map_err(|e| {
            BusError::Interface(format!(
                "cannot open the kernel's ISO-TP on '{iface}' ({e}); load it with: sudo modprobe can-isotp"
            ))
        })?;
        // `AsyncFd::new` is deprecated because a type may close or swap the fd it
        // reports while the reactor watches it (tokio #8587); `IsoTpSocket` owns its
        // one fd from open to drop, which is the contract `AsyncFd::register` asks
        // for, and this crate forbids `unsafe`.
        #[allow(deprecated)]
        let registered = sock.set_nonblocking(true).and_then(|()| AsyncFd::new(sock));
        registered
            .map(|sock| KernelIsoTp {
                sock,
                iface: iface.to_string(),
            })
            .map_err(|source| BusError::Io {
                iface: iface.to_string(),
                source,
            })
    }

    /// The next whole message. A transfer the kernel aborted (a consecutive frame
    /// missing past N_Cr, a wrong sequence number) is an error here, once.
    pub async fn recv(&mut self) -> Result<Vec<u8>, BusError> {
        loop {
            let mut guard = self
                .sock
                .readable_mut()
                .await
                .map_err(|source| BusError::Io {
                    iface: self.iface.clone(),
                    source,
                })?;
            match guard.try_io(|s| s.get_mut().read().map(<[u8]>::to_vec)) {
                Ok(r) => {
                    return r.map_err(|source| BusError::Io {
                        iface: self.iface.clone(),
                        source,
                    })
                }
                Err(_would_block) => continue,
            }
        }
    }

    /// Starts sending `msg`. `Ok(false)`: the previous message is still going out
    /// (the kernel takes one at a time); try again later.
    pub fn try_send(&self, msg: &[u8]) -> Result<bool, BusError> {
        match self.sock.get_ref().write(msg) {
            Ok(()) => Ok(true),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(false),
            Err(source) => Err(BusError::Io {
                iface: self.iface.clone(),
                source,
            }),
        }
    }

    pub fn name(&self) -> &str {
        &self.iface
    }
}
