//! The TCU's diagnostics on the Linux kernel's ISO-TP (`tcu --isotp`): physically
//! addressed requests and every response as whole messages on a kernel socket, the
//! core's own ISO-TP out of the way (`Tcu::use_outside_isotp`). Functional requests
//! stay raw frames: ISO 15765-2 sends them as single frames, and a kernel socket on
//! the functional ID would answer a stray first frame with a flow control.
use crate::nvm::PersistedTcu;
use dct_core::Timestamp;
use dct_io::kernel_isotp::{KernelIsoTp, Options};
use dct_io::run::Side;
use dct_io::BusError;
use dct_tcu::Tcu;
use std::collections::VecDeque;

/// A node whose diagnostics can run on an outside ISO-TP.
pub trait Diagnosable {
    fn use_outside_isotp(&mut self);
    fn handle_diag_message(&mut self, now: Timestamp, req: &[u8]);
    fn poll_diag_message(&mut self) -> Option<Vec<u8>>;
}

impl Diagnosable for Tcu {
    fn use_outside_isotp(&mut self) {
        Tcu::use_outside_isotp(self);
    }
    fn handle_diag_message(&mut self, now: Timestamp, req: &[u8]) {
        Tcu::handle_diag_message(self, now, req);
    }
    fn poll_diag_message(&mut self) -> Option<Vec<u8>> {
        Tcu::poll_diag_message(self)
    }
}

impl Diagnosable for PersistedTcu {
    fn use_outside_isotp(&mut self) {
        self.tcu_mut().use_outside_isotp();
    }
    fn handle_diag_message(&mut self, now: Timestamp, req: &[u8]) {
        self.tcu_mut().handle_diag_message(now, req);
        // A write (0x2E) or a clear (0x14) is kept at once, as after a frame.
        self.save(now);
    }
    fn poll_diag_message(&mut self) -> Option<Vec<u8>> {
        self.tcu_mut().poll_diag_message()
    }
}

/// Responses held while the kernel still sends an earlier one, at most; a tester
/// that sends requests but no flow control loses the oldest beyond this.
const MAX_PENDING: usize = 16;

/// The kernel socket as the real-time loop's side path.
pub struct KernelDiag {
    sock: KernelIsoTp,
    pending: VecDeque<Vec<u8>>,
    dropped: u64,
}

impl KernelDiag {
    /// Opens the kernel socket for requests on `rx_id`, responses on `tx_id`, padded
    /// and paced as the core's own ISO-TP, and switches `node` to it.
    pub fn open<N: Diagnosable>(
        node: &mut N,
        iface: &str,
        rx_id: u16,
        tx_id: u16,
    ) -> Result<KernelDiag, BusError> {
        let sock = KernelIsoTp::open(iface, rx_id, tx_id, Options::default())?;
        node.use_outside_isotp();
        Ok(KernelDiag {
            sock,
            pending: VecDeque::new(),
            dropped: 0,
        })
    }
}

impl<N: Diagnosable> Side<N> for KernelDiag {
    async fn recv(&mut self) -> Result<Vec<u8>, BusError> {
        self.sock.recv().await
    }

    fn deliver(&mut self, node: &mut N, now: Timestamp, msg: &[u8]) {
        node.handle_diag_message(now, msg);
    }

    fn flush(&mut self, node: &mut N) {
        while let Some(m) = node.poll_diag_message() {
            if self.pending.len() == MAX_PENDING {
                self.pending.pop_front();
                self.dropped += 1;
                tracing::warn!(
                    dropped = self.dropped,
                    "diagnostics: a response dropped, {MAX_PENDING} wait behind one the tester does not take (no flow control)"
                );
            }
            self.pending.push_back(m);
        }
        while let Some(m) = self.pending.front() {
            match self.sock.try_send(m) {
                Ok(true) => {
                    self.pending.pop_front();
                }
                Ok(false) => break, // the kernel still sends the one before
                Err(e) => {
                    tracing::warn!("diagnostics: a response not sent: {e}");
                    self.pending.pop_front();
                }
            }
        }
    }
}
