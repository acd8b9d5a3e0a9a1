//! An in-process CAN bus: every frame a port sends reaches every other port, in order.
//!
//! For unit tests and single-process runs only; the product is tested on a real vcan0.
//! Like a CAN bus with SocketCAN's default loopback, a sender does not receive its own
//! frames, and every other port receives every frame (no arbitration, no loss).
use crate::{BusError, Frame, Transport};
use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};
use tokio::sync::Notify;

#[derive(Default)]
struct Inner {
    queues: Vec<VecDeque<Frame>>,
}

/// The bus; [`connect`](InProcessBus::connect) makes a port for each node.
#[derive(Clone, Default)]
pub struct InProcessBus {
    inner: Arc<Mutex<Inner>>,
    wakers: Arc<Mutex<Vec<Arc<Notify>>>>,
}

/// One node's attachment to an [`InProcessBus`].
pub struct Port {
    bus: InProcessBus,
    index: usize,
    notify: Arc<Notify>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic in another thread while holding the lock leaves plain queues behind;
    // they are still consistent, so carry on rather than poison the whole run.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl InProcessBus {
    pub fn new() -> Self {
        Self::default()
    }

    /// A new port; it receives the frames sent after this call.
    pub fn connect(&self) -> Port {
        let mut inner = lock(&self.inner);
        inner.queues.push(VecDeque::new());
        let notify = Arc::new(Notify::new());
        lock(&self.wakers).push(notify.clone());
        Port {
            bus: self.clone(),
            index: inner.queues.len() - 1,
            notify,
        }
    }
}

impl Port {
    /// Puts a frame on the bus for every other port.
    pub fn send_now(&self, frame: &Frame) {
        let mut inner = lock(&self.bus.inner);
        for (i, q) in inner.queues.iter_mut().enumerate() {
            if i != self.index {
                q.push_back(*frame);
            }
        }
        drop(inner);
        for (i, n) in lock(&self.bus.wakers).iter().enumerate() {
            if i != self.index {
                n.notify_one();
            }
        }
    }

    /// The oldest frame not yet received, if any.
    pub fn try_recv(&self) -> Option<Frame> {
        lock(&self.bus.inner)
            .queues
            .get_mut(self.index)?
            .pop_front()
    }
}

impl Transport for Port {
    async fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        self.send_now(frame);
        Ok(())
    }

    async fn recv(&mut self) -> Result<Frame, BusError> {
        loop {
            if let Some(f) = self.try_recv() {
                return Ok(f);
            }
            self.notify.notified().await;
        }
    }

    fn name(&self) -> &str {
        "in-process"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_other_port_gets_every_frame_in_order() {
        let bus = InProcessBus::new();
        let (a, b, c) = (bus.connect(), bus.connect(), bus.connect());
        let f1 = Frame::standard(1, &[1]).unwrap();
        let f2 = Frame::standard(2, &[2]).unwrap();
        a.send_now(&f1);
        b.send_now(&f2);
        assert_eq!(a.try_recv(), Some(f2));
        assert_eq!(a.try_recv(), None);
        assert_eq!(b.try_recv(), Some(f1));
        assert_eq!(
            (c.try_recv(), c.try_recv(), c.try_recv()),
            (Some(f1), Some(f2), None)
        );
    }

    #[tokio::test]
    async fn recv_waits_for_a_frame() {
        let bus = InProcessBus::new();
        let mut a = bus.connect();
        let b = bus.connect();
        let f = Frame::standard(0x42, &[9]).unwrap();
        let task = tokio::spawn(async move { a.recv().await });
        tokio::task::yield_now().await;
        b.send_now(&f);
        assert_eq!(task.await.unwrap().unwrap(), f);
    }
}
