//! The two ways to drive [`Node`]s: in real time over a [`Transport`] (the binaries),
//! and in lockstep virtual time over the in-process bus (tests, single-process runs).
use crate::inproc::{InProcessBus, Port};
use crate::{BusError, Frame, Node, Timestamp, Transport};
use dct_core::Event;
use std::future::Future;
use std::time::Duration;

/// What a real-time run did, for the log line at exit.
#[derive(Debug, Default, Clone, Copy)]
pub struct RunStats {
    pub received: u64,
    pub sent: u64,
    pub send_errors: u64,
    pub receive_errors: u64,
    /// How late `handle_timeout` ran after the deadline, at worst.
    pub max_lateness: Duration,
}

/// Runs `node` on `transport` in real time until `shutdown` completes.
///
/// Deadlines are absolute (start + `poll_timeout`), so a late wake-up does not
/// push every later cycle back: the mean period stays exact. I/O errors (an
/// interface that goes down, a full queue) are logged and counted, and the loop goes
/// on, so a node survives `ip link set vcan0 down` and resumes when it comes back up.
///
/// Every event of the node goes to `on_event` as soon as the call that raised it
/// returns.
pub async fn realtime<N: Node, T: Transport>(
    node: &mut N,
    transport: &mut T,
    shutdown: impl Future<Output = ()>,
    on_event: &mut impl FnMut(Event),
) -> RunStats {
    let start = tokio::time::Instant::now();
    let mut stats = RunStats::default();
    let mut last_error_log: Option<tokio::time::Instant> = None;
    tokio::pin!(shutdown);
    loop {
        let deadline = node.poll_timeout().map(|t| start + t);
        let sleep = async {
            match deadline {
                Some(d) => tokio::time::sleep_until(d).await,
                None => std::future::pending::<()>().await,
            }
        };
        tokio::select! {
            biased;
            _ = &mut shutdown => break,
            _ = sleep => {
                // Frames already queued arrived before this (late) wake-up: hand them
                // over first, so that a process that was not scheduled for a while does
                // not take the queue it has not read yet for a silent bus. Bounded, so
                // a flood cannot hold the timer back.
                for _ in 0..64 {
                    let ready = tokio::select! {
                        biased;
                        r = transport.recv() => Some(r),
                        _ = std::future::ready(()) => None,
                    };
                    match ready {
                        Some(Ok(f)) => {
                            stats.received += 1;
                            node.handle_frame(start.elapsed(), &f);
                        }
                        _ => break,
                    }
                }
                let now = start.elapsed();
                if let Some(d) = deadline {
                    stats.max_lateness = stats.max_lateness.max(tokio::time::Instant::now() - d);
                }
                node.handle_timeout(now);
            }
            r = transport.recv() => match r {
                Ok(f) => {
                    stats.received += 1;
                    node.handle_frame(start.elapsed(), &f);
                }
                Err(e) => {
                    stats.receive_errors += 1;
                    log_rate_limited(&mut last_error_log, &e);
                    // Do not spin on a dead interface; the timers keep running meanwhile.
                    tokio::time::sleep(Duration::from_millis(20)).await;
                    node.handle_timeout(start.elapsed());
                }
            },
        }
        while let Some(f) = node.poll_transmit() {
            send_counted(transport, &f, &mut stats, &mut last_error_log).await;
        }
        while let Some(e) = node.poll_event() {
            on_event(e);
        }
    }
    stats
}

/// A lockstep control frame, as the binary decodes it from the DBC (this crate knows
/// no frame layouts).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    /// `SIM_Step`: step `number` of `size` (virtual time `number * size`), the turn of
    /// node `turn`.
    Step {
        number: u32,
        size: Duration,
        turn: u8,
    },
    /// This node's turn in step `number`, of the size the last `Step` gave (the plant
    /// takes its turn on the TCU's acknowledgement, without a round trip to the driver).
    Go { number: u32 },
    /// Any other lockstep frame (another node's acknowledgement): not for the node.
    Other,
}

/// Tells the lockstep control frames (`Some`) from every other frame (`None`).
pub type Classify = Box<dyn Fn(&Frame) -> Option<Control>>;
/// Builds this node's acknowledgement of step n.
pub type Ack = Box<dyn Fn(u32) -> Frame>;

/// How a node takes part in lockstep time over a real bus.
pub struct LockstepProtocol {
    pub classify: Classify,
    /// This node's turn code in `SIM_Step`.
    pub me: u8,
    pub ack: Ack,
}

/// Runs `node` on `transport` in lockstep virtual time until `shutdown` completes:
/// time advances only when the driver sends a step, never with the wall clock.
///
/// Every frame is tagged with the step during which it arrived (the last `SIM_Step`
/// seen on the bus) and handed to the node at its first turn of a later step, stamped
/// with that step's time, so a node computes step n from what was sent up to step
/// n - 1, never from what a node ahead of it in the same step sent. That is the
/// in-process [`Lockstep`]'s order (all nodes compute at an instant, then exchange),
/// and it makes the frames on the bus, and their order, the same on every run: each
/// node sends only in its turn, and acknowledges once it has sent everything.
pub async fn lockstep<N: Node, T: Transport>(
    node: &mut N,
    transport: &mut T,
    proto: &LockstepProtocol,
    shutdown: impl Future<Output = ()>,
    on_event: &mut impl FnMut(Event),
) -> RunStats {
    let mut stats = RunStats::default();
    let mut last_error_log: Option<tokio::time::Instant> = None;
    let mut tag: (u32, Timestamp) = (0, Duration::ZERO);
    let mut pending: std::collections::VecDeque<(u32, Timestamp, Frame)> = Default::default();
    let mut done: Option<u32> = None;
    let mut step_size = Duration::ZERO;
    tokio::pin!(shutdown);
    loop {
        let f = tokio::select! {
            biased;
            _ = &mut shutdown => break,
            r = transport.recv() => match r {
                Ok(f) => f,
                Err(e) => {
                    stats.receive_errors += 1;
                    log_rate_limited(&mut last_error_log, &e);
                    tokio::time::sleep(Duration::from_millis(20)).await;
                    continue;
                }
            },
        };
        stats.received += 1;
        let (number, size, turn) = match (proto.classify)(&f) {
            None => {
                pending.push_back((tag.0, tag.1, f));
                continue;
            }
            Some(Control::Other) => continue,
            Some(Control::Step { number, size, turn }) => {
                step_size = size;
                (number, size, turn)
            }
            Some(Control::Go { number }) => (number, step_size, proto.me),
        };
        let t = size.saturating_mul(number);
        tag = (number, t);
        if turn != proto.me {
            continue;
        }
        if done.is_some_and(|d| number <= d) {
            tracing::warn!("lockstep: step {number} after step {done:?}: ignored");
            continue;
        }
        while pending.front().is_some_and(|(k, _, _)| *k < number) {
            if let Some((_, at, frame)) = pending.pop_front() {
                node.handle_frame(at, &frame);
            }
        }
        // Every deadline up to the step's time, at that time. By the `Node` contract one
        // call moves the deadline past `t`; a node that breaks it is reported, not looped on.
        while node.poll_timeout().is_some_and(|d| d <= t) {
            node.handle_timeout(t);
            if !dct_core::deadline_moved_past(node, t) {
                tracing::error!("lockstep: the node left its deadline at or before {t:?}, against the Node contract");
                break;
            }
        }
        while let Some(out) = node.poll_transmit() {
            send_counted(transport, &out, &mut stats, &mut last_error_log).await;
        }
        while let Some(e) = node.poll_event() {
            on_event(e);
        }
        let ack = (proto.ack)(number);
        send_counted(transport, &ack, &mut stats, &mut last_error_log).await;
        done = Some(number);
    }
    stats
}

/// Sends `frame`, counting it as sent or as a send error (logged at most once a second).
async fn send_counted<T: Transport>(
    transport: &mut T,
    frame: &Frame,
    stats: &mut RunStats,
    last_error_log: &mut Option<tokio::time::Instant>,
) {
    match transport.send(frame).await {
        Ok(()) => stats.sent += 1,
        Err(e) => {
            stats.send_errors += 1;
            log_rate_limited(last_error_log, &e);
        }
    }
}

fn log_rate_limited(last: &mut Option<tokio::time::Instant>, e: &BusError) {
    let now = tokio::time::Instant::now();
    if last.is_none_or(|t| now - t > Duration::from_secs(1)) {
        tracing::warn!("{e} (further errors within 1 s are not logged)");
        *last = Some(now);
    }
}

/// Steps several nodes together in virtual time over an [`InProcessBus`].
///
/// Time jumps straight to the earliest `poll_timeout`; frames reach the other nodes
/// at the instant they are sent. Nodes are served in the order given, so a run is
/// reproducible frame for frame.
pub struct Lockstep {
    bus: InProcessBus,
    ports: Vec<Port>,
    now: Timestamp,
}

impl Lockstep {
    /// A lockstep bus for `nodes` nodes.
    pub fn new(nodes: usize) -> Self {
        let bus = InProcessBus::new();
        let ports = (0..nodes).map(|_| bus.connect()).collect();
        Lockstep {
            bus,
            ports,
            now: Duration::ZERO,
        }
    }

    /// A port on the same bus for something that is not a node (a recorder, a test).
    pub fn tap(&self) -> Port {
        self.bus.connect()
    }

    /// Virtual time reached so far.
    pub fn now(&self) -> Timestamp {
        self.now
    }

    /// Runs until virtual time `until`, calling `sink` with every frame sent.
    pub fn run_until(
        &mut self,
        nodes: &mut [&mut dyn Node],
        until: Timestamp,
        mut sink: impl FnMut(Timestamp, &Frame),
    ) -> Result<(), BusError> {
        if nodes.len() != self.ports.len() {
            return Err(BusError::Interface(format!(
                "lockstep bus built for {} nodes, given {}",
                self.ports.len(),
                nodes.len()
            )));
        }
        while let Some(next) = nodes.iter().filter_map(|n| n.poll_timeout()).min() {
            if next > until {
                break;
            }
            self.now = self.now.max(next);
            for n in nodes.iter_mut() {
                if n.poll_timeout().is_some_and(|t| t <= self.now) {
                    n.handle_timeout(self.now);
                }
            }
            self.exchange(nodes, &mut sink);
        }
        self.now = self.now.max(until);
        Ok(())
    }

    /// Moves frames until no node has anything left to send.
    fn exchange(&mut self, nodes: &mut [&mut dyn Node], sink: &mut impl FnMut(Timestamp, &Frame)) {
        loop {
            let mut moved = false;
            for (n, p) in nodes.iter_mut().zip(&self.ports) {
                while let Some(f) = n.poll_transmit() {
                    p.send_now(&f);
                    sink(self.now, &f);
                    moved = true;
                }
            }
            for (n, p) in nodes.iter_mut().zip(&self.ports) {
                while let Some(f) = p.try_recv() {
                    n.handle_frame(self.now, &f);
                }
            }
            if !moved {
                break;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sends a frame every `period`, counts what it hears.
    struct Ticker {
        id: u16,
        period: Duration,
        next: Duration,
        out: Vec<Frame>,
        heard: Vec<(Timestamp, u32)>,
    }

    impl Node for Ticker {
        fn handle_frame(&mut self, now: Timestamp, f: &Frame) {
            self.heard.push((now, f.raw_id()));
        }
        fn handle_timeout(&mut self, now: Timestamp) {
            while self.next <= now {
                self.out.push(Frame::standard(self.id, &[]).unwrap());
                self.next += self.period;
            }
        }
        fn poll_transmit(&mut self) -> Option<Frame> {
            self.out.pop()
        }
        fn poll_timeout(&self) -> Option<Timestamp> {
            Some(self.next)
        }
    }

    fn ticker(id: u16, ms: u64) -> Ticker {
        Ticker {
            id,
            period: Duration::from_millis(ms),
            next: Duration::ZERO,
            out: vec![],
            heard: vec![],
        }
    }

    #[test]
    fn lockstep_runs_at_virtual_cycle_times() {
        let (mut a, mut b) = (ticker(1, 10), ticker(2, 20));
        let mut ls = Lockstep::new(2);
        let mut log = vec![];
        ls.run_until(&mut [&mut a, &mut b], Duration::from_millis(100), |t, f| {
            log.push((t, f.raw_id()))
        })
        .unwrap();
        assert_eq!(log.iter().filter(|(_, id)| *id == 1).count(), 11);
        assert_eq!(log.iter().filter(|(_, id)| *id == 2).count(), 6);
        // b hears a's frames at the instants a sent them, and never its own.
        assert_eq!(b.heard.len(), 11);
        assert_eq!(b.heard[3], (Duration::from_millis(30), 1));
        assert!(a.heard.iter().all(|(_, id)| *id == 2));
    }

    #[tokio::test(start_paused = true)]
    async fn realtime_keeps_absolute_deadlines() {
        let bus = InProcessBus::new();
        let mut port = bus.connect();
        let rec = bus.connect();
        let mut a = ticker(7, 10);
        let stats = realtime(
            &mut a,
            &mut port,
            tokio::time::sleep(Duration::from_millis(995)),
            &mut |_| {},
        )
        .await;
        let mut n = 0;
        while rec.try_recv().is_some() {
            n += 1;
        }
        assert_eq!(n, 100);
        assert_eq!(stats.sent, 100);
    }
}
