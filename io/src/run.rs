//! The two ways to drive [`Node`]s: in real time over a [`Transport`] (the binaries),
//! and in lockstep virtual time over the in-process bus (tests, single-process runs).
use crate::inproc::{InProcessBus, Port};
use crate::wake::Wake;
use crate::{BusError, Frame, Node, Timestamp, Transport};
use dct_core::Event;
use std::collections::VecDeque;
use std::future::Future;
use std::time::{Duration, SystemTime};

/// What a real-time run did, for the log line at exit.
#[derive(Debug, Default, Clone, Copy)]
pub struct RunStats {
    pub received: u64,
    pub sent: u64,
    pub send_errors: u64,
    pub receive_errors: u64,
    /// How late `handle_timeout` ran after the deadline, at worst.
    pub max_lateness: Duration,
    /// The longest the node's own work on a timer took (`handle_timeout`): what one
    /// cycle needs of a CPU at most, the physics' or the strategy's cost at its worst.
    pub max_cycle_work: Duration,
    /// When (since the start) that cycle was due.
    pub max_cycle_work_at: Duration,
}

/// Which timer the real-time loop waits on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Timer {
    /// A `timerfd` at absolute deadlines, microseconds late at most where the kernel
    /// runs the node when due (Linux; elsewhere tokio's timer, logged): the binaries'.
    Precise,
    /// tokio's timer, 1 ms resolution: the one its paused test clock drives.
    Tokio,
}

/// Runs `node` on `transport` in real time until `shutdown` completes.
///
/// Deadlines are absolute (start + `poll_timeout`), so a late wake-up does not
/// push every later cycle back: the mean period stays exact. [`Timer::Precise`]
/// sends a node's cycles within microseconds of their deadlines, not up to 2 ms
/// after as tokio's millisecond timer does (`crate::wake`). I/O errors (an
/// interface that goes down, a full queue) are logged and counted, and the loop goes
/// on, so a node survives `ip link set vcan0 down` and resumes when it comes back up.
///
/// Every event of the node goes to `on_event` with the wall clock read as the call that
/// raised it returned, before the frames that call queued go out, so on the candump clock
/// an event comes before the frames it caused; `on_event` itself runs after they went
/// out, so writing the event holds no frame back.
pub async fn realtime<N: Node, T: Transport>(
    node: &mut N,
    transport: &mut T,
    timer: Timer,
    shutdown: impl Future<Output = ()>,
    on_event: &mut impl FnMut(Event, SystemTime),
) -> RunStats {
    realtime_with(node, transport, &mut NoSide, timer, shutdown, on_event).await
}

/// A second path between a node and the outside, besides its frames: whole messages
/// on a socket of their own, such as the Linux kernel's ISO-TP carrying the TCU's
/// diagnostics. The real-time loop waits on it with the bus and the timers.
#[allow(async_fn_in_trait)]
pub trait Side<N> {
    /// The next message from outside.
    async fn recv(&mut self) -> Result<Vec<u8>, BusError>;
    /// Hands `msg` to the node at `now`.
    fn deliver(&mut self, node: &mut N, now: Timestamp, msg: &[u8]);
    /// Sends what the node has for outside, without waiting: what cannot go yet
    /// stays queued for the next call (the loop calls it at least every cycle).
    fn flush(&mut self, node: &mut N);
}

/// No side path: frames only.
pub struct NoSide;

impl<N> Side<N> for NoSide {
    async fn recv(&mut self) -> Result<Vec<u8>, BusError> {
        std::future::pending().await
    }
    fn deliver(&mut self, _node: &mut N, _now: Timestamp, _msg: &[u8]) {}
    fn flush(&mut self, _node: &mut N) {}
}

/// [`realtime`] with a [`Side`] path as well.
pub async fn realtime_with<N: Node, T: Transport, S: Side<N>>(
    node: &mut N,
    transport: &mut T,
    side: &mut S,
    timer: Timer,
    shutdown: impl Future<Output = ()>,
    on_event: &mut impl FnMut(Event, SystemTime),
) -> RunStats {
    let start = tokio::time::Instant::now();
    let mut wake = match timer {
        Timer::Precise => Wake::precise(start),
        Timer::Tokio => Wake::Tokio,
    };
    let mut stats = RunStats::default();
    let mut last_error_log: Option<tokio::time::Instant> = None;
    tokio::pin!(shutdown);
    loop {
        let due = node.poll_timeout();
        let deadline = due.map(|t| start + t);
        let sleep = async {
            match due {
                Some(t) => wake.until(start, t).await,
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
                let work = std::time::Instant::now();
                node.handle_timeout(now);
                if work.elapsed() > stats.max_cycle_work {
                    stats.max_cycle_work = work.elapsed();
                    stats.max_cycle_work_at = now;
                }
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
            m = side.recv() => match m {
                Ok(msg) => side.deliver(node, start.elapsed(), &msg),
                Err(e) => {
                    // Logged and counted, no pause: a socket error is reported once
                    // (the kernel's ISO-TP keeps a link-down error until its next read,
                    // which a frame wakes up seconds later; a 20 ms pause there held
                    // TCU_Status back to a 30.7 ms gap in a CI run of the flood).
                    stats.receive_errors += 1;
                    log_rate_limited(&mut last_error_log, &e);
                }
            },
        }
        let raised = take_events(node);
        while let Some(f) = node.poll_transmit() {
            send_counted(transport, &f, &mut stats, &mut last_error_log).await;
        }
        for (e, wall) in raised {
            on_event(e, wall);
        }
        side.flush(node);
        // No side path raises events on a flush today; one that did would have them here.
        for (e, wall) in take_events(node) {
            on_event(e, wall);
        }
    }
    stats
}

/// The events `node` has raised, each with the wall clock as the first was taken: taken
/// before the frames the same call queued are sent, so that an event's stamp is not
/// later than those frames on the bus (a LossDetected event stamped after the
/// TCU_Status that reported the fault made that frame look like a fault with no cause).
/// A cycle without events reads no clock and allocates nothing.
fn take_events<N: Node>(node: &mut N) -> Vec<(Event, SystemTime)> {
    let mut raised = Vec::new();
    let mut wall = None;
    while let Some(e) = node.poll_event() {
        raised.push((e, *wall.get_or_insert_with(SystemTime::now)));
    }
    raised
}

/// Who sent a frame, by the DBC's transmitter of its ID. The order is the canonical
/// order of a step: the driver's frames (from `SIM_Step` on), then the TCU's, then
/// the plant's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Sender {
    /// The driver, and any ID the DBC does not know.
    Driver,
    Tcu,
    Plant,
}

/// A lockstep control frame, as the binary decodes it from the DBC (this crate knows
/// no frame layouts).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    /// `SIM_Step`: step `number` of `size` (virtual time `number * size`), the turn of
    /// node `turn`; it closes the driver's step `number - 1`, in which the driver sent
    /// `frames` frames after its `SIM_Step`.
    Step {
        number: u32,
        size: Duration,
        turn: u8,
        frames: u32,
    },
    /// Its sender's acknowledgement of step `number` (`SIM_TcuAck`, `SIM_PlantAck`):
    /// the sender's last frame of that step, after `frames` others.
    Ack { number: u32, frames: u32 },
    /// A malformed control frame: neither a step nor a frame for the node.
    Other,
}

/// A frame's sender, and whether it is a lockstep control frame (`Some`).
pub type Classify = Box<dyn Fn(&Frame) -> (Sender, Option<Control>)>;
/// Builds this node's acknowledgement of step n, after the node's `frames` frames of it.
pub type Ack = Box<dyn Fn(u32, u32) -> Frame>;

/// How a node takes part in lockstep time over a real bus.
pub struct LockstepProtocol {
    pub classify: Classify,
    /// This node: [`Sender::Tcu`] or [`Sender::Plant`].
    pub me: Sender,
    /// This node's turn code in `SIM_Step`.
    pub turn: u8,
    pub ack: Ack,
}

/// The tagging of received frames with their step, and when this node's turn is due.
///
/// A frame is tagged with the step its *sender* sent it in, known from that sender's
/// own closing frames: `SIM_Step` n closes the driver's step n - 1, `SIM_TcuAck` n
/// and `SIM_PlantAck` n close the TCU's and the plant's step n, and each says how many
/// frames the step had. A frame that arrives while its sender's last closing frame
/// still counts frames not received belongs to that closed step; any other to the
/// sender's next step (the driver's current one). The bus keeps no order across
/// senders, and on vcan not even one sender's: frames are queued per CPU, so a
/// sender that moves to another CPU between two sends can see the second overtake
/// the first, its acknowledgement overtake its last frame.
///
/// Turn n hands over the frames tagged < n and needs every other sender's frames of
/// step n - 1 with their closing frames: the TCU waits for `SIM_Step` n (its turn)
/// and `SIM_PlantAck` n - 1 (but not on its first turn); the plant for `SIM_TcuAck` n
/// (its turn), also every TCU frame of step n, and `SIM_Step` n, in either order. The
/// driver sends its own frames of step n after `SIM_Step` n: at once when it runs a
/// batch of steps (the `SIM_Step`s of the whole batch, each followed by its frames, go
/// out before the first turn is taken, and the turns are queued), else once it holds
/// both acknowledgements of step n. Either way each sender sends its frames of step n
/// after its closing frame of step n - 1 and before that of step n; a count sorts out
/// a frame that one closing frame overtook, so a batching driver must keep its frames
/// in order (pinned to one CPU, as dct-replay is). A turn takes only frames of earlier
/// steps: a batch gives the nodes the same frames at the same turns as one step at a time.
struct Tags {
    me: Sender,
    turn: u8,
    size: Duration,
    step: Option<u32>,
    tcu_ack: Option<u32>,
    plant_ack: Option<u32>,
    /// Per sender ([`Sender`] as index): frames received since its last closing frame.
    open: [u32; 3],
    /// Per sender: frames of its last closed step still to come.
    owed: [u32; 3],
    /// Steps that gave this node its turn and that it has not taken yet, in order (more
    /// than one when the driver runs a batch of steps).
    due: VecDeque<u32>,
    done: Option<u32>,
    /// (step, sender, virtual time of the step, frame), in arrival order.
    pending: Vec<(u32, Sender, Timestamp, Frame)>,
    /// Frames tagged with a step after the last `SIM_Step` (or, at the plant, the last
    /// `SIM_TcuAck`) seen: frames that overtook their step's opening frame from another
    /// sender, for the log at exit. (A frame of an earlier step is normal in a batch.)
    crossed: u64,
    /// Frames that arrived after their sender's closing frame of their step: how often
    /// the bus reordered one sender's frames, for the log at exit.
    late: u64,
    /// Frames a closing frame did not count (another process on the bus).
    uncounted: u64,
}

impl Tags {
    fn new(me: Sender, turn: u8) -> Self {
        Tags {
            me,
            turn,
            size: Duration::ZERO,
            step: None,
            tcu_ack: None,
            plant_ack: None,
            open: [0; 3],
            owed: [0; 3],
            due: VecDeque::new(),
            done: None,
            pending: Vec::new(),
            crossed: 0,
            late: 0,
            uncounted: 0,
        }
    }

    /// The step of a frame from `s` that its sender's last closing frame did not count.
    fn tag(&self, s: Sender) -> u32 {
        match s {
            Sender::Driver => self.step.unwrap_or(0),
            Sender::Tcu => self.tcu_ack.map_or(0, |a| a.saturating_add(1)),
            Sender::Plant => self.plant_ack.map_or(0, |a| a.saturating_add(1)),
        }
    }

    /// `s`'s closing frame, after `frames` frames of its step.
    fn close(&mut self, s: Sender, frames: u32) {
        let i = s as usize;
        if self.owed[i] > 0 {
            tracing::warn!(
                "lockstep: {s:?} closed a step while {} frames of its previous one never arrived",
                self.owed[i]
            );
        }
        let open = std::mem::take(&mut self.open[i]);
        self.owed[i] = frames.saturating_sub(open);
        self.uncounted += u64::from(open.saturating_sub(frames));
    }

    fn receive(&mut self, (sender, control): (Sender, Option<Control>), f: Frame) {
        let trigger = match (control, sender) {
            (None, _) => {
                let i = sender as usize;
                let k = if self.owed[i] > 0 {
                    self.owed[i] -= 1;
                    self.late += 1;
                    self.tag(sender).saturating_sub(1)
                } else {
                    self.open[i] += 1;
                    self.tag(sender)
                };
                let old = match self.me {
                    Sender::Plant => self.step.max(self.tcu_ack),
                    _ => self.step,
                };
                // Ahead of the last step seen: the frame overtook its step's SIM_Step (a
                // frame of an earlier step is normal in a batch, whose SIM_Steps go ahead).
                self.crossed += u64::from(old.unwrap_or(0) < k);
                self.pending
                    .push((k, sender, self.size.saturating_mul(k), f));
                None
            }
            (Some(Control::Other), _) => None,
            (
                Some(Control::Step {
                    number,
                    size,
                    turn,
                    frames,
                }),
                _,
            ) => {
                self.close(Sender::Driver, frames);
                self.step = Some(number);
                self.size = size;
                (turn == self.turn).then_some(number)
            }
            (Some(Control::Ack { number, frames }), Sender::Tcu) => {
                self.close(Sender::Tcu, frames);
                self.tcu_ack = Some(number);
                // The plant's turn follows the TCU's, without a round trip to the driver.
                (self.me == Sender::Plant).then_some(number)
            }
            (Some(Control::Ack { number, frames }), Sender::Plant) => {
                self.close(Sender::Plant, frames);
                self.plant_ack = Some(number);
                None
            }
            (Some(Control::Ack { .. }), Sender::Driver) => None,
        };
        if let Some(n) = trigger {
            let last = self.due.back().copied().or(self.done);
            if last.is_some_and(|d| n <= d) {
                tracing::warn!("lockstep: step {n} after step {last:?}: ignored");
            } else {
                self.due.push_back(n);
            }
        }
    }

    /// The step whose turn can be taken now.
    fn ready(&self) -> Option<u32> {
        let n = *self.due.front()?;
        let complete = |s: Sender| self.owed[s as usize] == 0;
        let others = match self.me {
            Sender::Plant => self.step.is_some_and(|s| s >= n) && complete(Sender::Tcu),
            _ => {
                self.done.is_none()
                    || n == 0
                    || self.plant_ack.is_some_and(|a| a >= n - 1) && complete(Sender::Plant)
            }
        };
        (others && complete(Sender::Driver)).then_some(n)
    }

    /// The frames for turn n (tagged < n), by step, then sender, then arrival.
    fn take(&mut self, n: u32) -> Vec<(Timestamp, Frame)> {
        let (mut now, later): (Vec<_>, Vec<_>) =
            self.pending.drain(..).partition(|(k, _, _, _)| *k < n);
        self.pending = later;
        // Stable: each sender's frames stay in their arrival order.
        now.sort_by_key(|(k, s, _, _)| (*k, *s));
        self.due.retain(|&d| d > n);
        self.done = Some(n);
        now.into_iter().map(|(_, _, at, f)| (at, f)).collect()
    }
}

/// Runs `node` on `transport` in lockstep virtual time until `shutdown` completes:
/// time advances only when the driver sends a step, never with the wall clock.
///
/// Every frame is tagged with the step its sender sent it in ([`Tags`]) and handed to
/// the node at its first turn of a later step, stamped with its step's time, so a
/// node computes step n from what was sent up to step n - 1, never from what a node
/// ahead of it in the same step sent. That is the in-process [`Lockstep`]'s order (all
/// nodes compute at an instant, then exchange), and it makes the frames on the bus
/// the same on every run: each node sends only in its turn, and acknowledges once it
/// has sent everything.
pub async fn lockstep<N: Node, T: Transport>(
    node: &mut N,
    transport: &mut T,
    proto: &LockstepProtocol,
    shutdown: impl Future<Output = ()>,
    on_event: &mut impl FnMut(Event, SystemTime),
) -> RunStats {
    let mut stats = RunStats::default();
    let mut last_error_log: Option<tokio::time::Instant> = None;
    let mut tags = Tags::new(proto.me, proto.turn);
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
        tags.receive((proto.classify)(&f), f);
        // One frame can make more than one queued turn ready (a batch's SIM_Steps came
        // ahead): each is taken before the next frame is read.
        while let Some(number) = tags.ready() {
            let t = tags.size.saturating_mul(number);
            for (at, frame) in tags.take(number) {
                node.handle_frame(at, &frame);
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
            let raised = take_events(node);
            let mut sent = 0u32;
            while let Some(out) = node.poll_transmit() {
                // A frame that did not go out is not counted: the receivers would wait for it.
                if send_counted(transport, &out, &mut stats, &mut last_error_log).await {
                    sent = sent.saturating_add(1);
                }
            }
            for (e, wall) in raised {
                on_event(e, wall);
            }
            let ack = (proto.ack)(number, sent);
            send_counted(transport, &ack, &mut stats, &mut last_error_log).await;
        }
    }
    if tags.crossed > 0 {
        tracing::info!(
            "lockstep: {} frames arrived before the frame that opened their step, from another sender (tagged by their sender)",
            tags.crossed
        );
    }
    if tags.late > 0 {
        tracing::info!(
            "lockstep: {} frames arrived after their sender's own closing frame of their step (one sender's frames reordered by the bus; tagged by the count)",
            tags.late
        );
    }
    if tags.uncounted > 0 {
        tracing::warn!(
            "lockstep: {} frames were not counted by their sender's closing frame (another process sending on the bus?)",
            tags.uncounted
        );
    }
    stats
}

/// Sends `frame`, counting it as sent or as a send error (logged at most once a second);
/// true when it was sent.
async fn send_counted<T: Transport>(
    transport: &mut T,
    frame: &Frame,
    stats: &mut RunStats,
    last_error_log: &mut Option<tokio::time::Instant>,
) -> bool {
    match transport.send(frame).await {
        Ok(()) => {
            stats.sent += 1;
            true
        }
        Err(e) => {
            stats.send_errors += 1;
            log_rate_limited(last_error_log, &e);
            false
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
        self.run_until_by_sender(nodes, until, |_, t, f| sink(t, f))
    }

    /// [`Lockstep::run_until`], the sink also told which node (its index in `nodes`)
    /// sent each frame.
    pub fn run_until_by_sender(
        &mut self,
        nodes: &mut [&mut dyn Node],
        until: Timestamp,
        mut sink: impl FnMut(usize, Timestamp, &Frame),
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
    fn exchange(
        &mut self,
        nodes: &mut [&mut dyn Node],
        sink: &mut impl FnMut(usize, Timestamp, &Frame),
    ) {
        loop {
            let mut moved = false;
            for (i, (n, p)) in nodes.iter_mut().zip(&self.ports).enumerate() {
                while let Some(f) = n.poll_transmit() {
                    p.send_now(&f);
                    sink(i, self.now, &f);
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

    /// A bus as a multi-CPU vcan may deliver it: a fixed sequence of frames, in an
    /// order that no real CAN wire would give; records what the node sends, with the
    /// number of frames delivered by then.
    struct Script {
        frames: std::collections::VecDeque<Frame>,
        delivered: usize,
        sent: Vec<(usize, Frame)>,
    }

    impl Transport for Script {
        async fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
            self.sent.push((self.delivered, *frame));
            Ok(())
        }
        async fn recv(&mut self) -> Result<Frame, BusError> {
            match self.frames.pop_front() {
                Some(f) => {
                    self.delivered += 1;
                    Ok(f)
                }
                None => std::future::pending().await,
            }
        }
        fn name(&self) -> &str {
            "script"
        }
    }

    /// What a node saw: a frame (time, ID, first byte) or a timer (a turn, at its time).
    #[derive(Debug, PartialEq, Eq)]
    enum Seen {
        Frame(u64, u32, u8),
        Turn(u64),
    }

    /// Sends one frame of `id` every 10 ms, and logs what it is given.
    struct Logger {
        id: u16,
        next: Duration,
        out: Vec<Frame>,
        seen: Vec<Seen>,
    }

    impl Node for Logger {
        fn handle_frame(&mut self, now: Timestamp, f: &Frame) {
            let ms = u64::try_from(now.as_millis()).unwrap();
            self.seen
                .push(Seen::Frame(ms, f.raw_id(), embedded_can::Frame::data(f)[0]));
        }
        fn handle_timeout(&mut self, now: Timestamp) {
            self.seen
                .push(Seen::Turn(u64::try_from(now.as_millis()).unwrap()));
            self.out.push(Frame::standard(self.id, &[0]).unwrap());
            self.next = now + Duration::from_millis(10);
        }
        fn poll_transmit(&mut self) -> Option<Frame> {
            self.out.pop()
        }
        fn poll_timeout(&self) -> Option<Timestamp> {
            Some(self.next)
        }
    }

    const DRV: u16 = 0x100; // DRV_Inputs, sent by DRIVER
    const TCU: u16 = 0x120; // TCU_Status, sent by TCU
    const PLANT: u16 = 0x200; // ACT1_Status, sent by PLANT

    fn data(id: u16, k: u8) -> Frame {
        Frame::standard(id, &[k]).unwrap()
    }
    /// `SIM_Step` n, closing the driver's step n - 1 after `frames` frames.
    fn step(n: u32, frames: u16) -> Frame {
        let mut m = dct_dbc::SimStep::zeroed();
        m.set_sim_step_number_raw_val(n);
        m.set_sim_step_size_raw_val(10_000);
        m.set_sim_step_node_raw_val(1); // the TCU's turn
        m.set_sim_step_driver_frames_raw_val(frames);
        Frame::from_frame(&m)
    }
    fn ack(who: crate::lockstep::Participant, n: u32, frames: u32) -> Frame {
        (crate::lockstep::protocol(who).ack)(n, frames)
    }

    /// Runs `who` (sending `id`) on `script`; what it saw, and its sends.
    async fn run_script(
        who: crate::lockstep::Participant,
        id: u16,
        script: Vec<Frame>,
    ) -> (Vec<Seen>, Vec<(usize, Frame)>) {
        let mut bus = Script {
            frames: script.into(),
            delivered: 0,
            sent: vec![],
        };
        let mut node = Logger {
            id,
            next: Duration::ZERO,
            out: vec![],
            seen: vec![],
        };
        let proto = crate::lockstep::protocol(who);
        let shutdown = tokio::time::sleep(Duration::from_secs(1));
        lockstep(&mut node, &mut bus, &proto, shutdown, &mut |_, _| {}).await;
        (node.seen, bus.sent)
    }

    #[tokio::test(start_paused = true)]
    async fn the_plant_tags_frames_by_their_senders_acknowledgements() {
        use crate::lockstep::Participant::{Plant, Tcu};
        let script = vec![
            step(0, 0),
            data(DRV, 0),
            data(TCU, 0),
            ack(Tcu, 0, 1), // turn 0: nothing before step 0
            // Step 1: the TCU's reaction to SIM_Step 1 overtakes it, and its
            // acknowledgement comes first: no turn before SIM_Step 1, and its frame
            // belongs to step 1 (handed over at turn 2), not to step 0.
            data(TCU, 1),
            ack(Tcu, 1, 1),
            step(1, 1), // turn 1
            data(DRV, 1),
            step(2, 1),
            data(TCU, 2),
            ack(Tcu, 2, 1), // turn 2
        ];
        let (seen, sent) = run_script(Plant, PLANT, script).await;
        assert_eq!(
            seen,
            [
                Seen::Turn(0),
                Seen::Frame(0, u32::from(DRV), 0),
                Seen::Frame(0, u32::from(TCU), 0),
                Seen::Turn(10),
                // Driver before TCU, though the TCU's frame arrived first.
                Seen::Frame(10, u32::from(DRV), 1),
                Seen::Frame(10, u32::from(TCU), 1),
                Seen::Turn(20),
            ]
        );
        let when: Vec<_> = sent.iter().map(|(k, f)| (*k, f.raw_id())).collect();
        let (plant, plant_ack) = (u32::from(PLANT), 0x52);
        // Turn 1 on SIM_Step 1 (the 7th frame), not on the TCU's acknowledgement.
        assert_eq!(
            when,
            [
                (4, plant),
                (4, plant_ack),
                (7, plant),
                (7, plant_ack),
                (11, plant),
                (11, plant_ack)
            ]
        );
    }

    #[tokio::test(start_paused = true)]
    async fn the_tcu_waits_for_the_plants_acknowledgement() {
        use crate::lockstep::Participant::{Plant, Tcu};
        let script = vec![
            step(0, 0), // turn 0: the first, nothing to wait for
            data(DRV, 0),
            // The plant's frames of step 0 come after SIM_Step 1 and the driver's
            // frames of step 1: no turn before SIM_PlantAck 0, and they belong to
            // step 0.
            step(1, 1),
            data(DRV, 1),
            data(PLANT, 0),
            ack(Plant, 0, 1), // turn 1
            data(PLANT, 1),
            ack(Plant, 1, 1),
            step(2, 1), // turn 2
        ];
        let (seen, sent) = run_script(Tcu, TCU, script).await;
        assert_eq!(
            seen,
            [
                Seen::Turn(0),
                Seen::Frame(0, u32::from(DRV), 0),
                Seen::Frame(0, u32::from(PLANT), 0),
                Seen::Turn(10),
                Seen::Frame(10, u32::from(DRV), 1),
                Seen::Frame(10, u32::from(PLANT), 1),
                Seen::Turn(20),
            ]
        );
        let when: Vec<_> = sent.iter().map(|(k, f)| (*k, f.raw_id())).collect();
        let (tcu, tcu_ack) = (u32::from(TCU), 0x51);
        assert_eq!(
            when,
            [
                (1, tcu),
                (1, tcu_ack),
                (6, tcu),
                (6, tcu_ack),
                (9, tcu),
                (9, tcu_ack)
            ]
        );
    }

    /// The acknowledgements a node sent: (frames delivered by then, step, frames counted).
    fn acks_sent(sent: &[(usize, Frame)]) -> Vec<(usize, u32, u16)> {
        sent.iter()
            .filter_map(|(k, f)| {
                match dct_dbc::decode(embedded_can::Frame::id(f), embedded_can::Frame::data(f)) {
                    Ok(dct_dbc::Messages::SimPlantAck(a)) => {
                        Some((*k, a.sim_plant_ack_step(), a.sim_plant_ack_frames()))
                    }
                    Ok(dct_dbc::Messages::SimTcuAck(a)) => {
                        Some((*k, a.sim_tcu_ack_step(), a.sim_tcu_ack_frames()))
                    }
                    _ => None,
                }
            })
            .collect()
    }

    /// Seed 35 of the CI's random timelines: the TCU's acknowledgement overtook its own
    /// status frame on vcan, and the plant took its turn without that frame.
    #[tokio::test(start_paused = true)]
    async fn an_acknowledgement_that_overtakes_its_senders_frame_waits_for_it() {
        use crate::lockstep::Participant::{Plant, Tcu};
        let script = vec![
            step(0, 0),
            data(TCU, 0),
            ack(Tcu, 0, 2), // two frames counted, one arrived
            data(TCU, 9),   // the late one: step 0, and the plant's turn 0 after it
            step(1, 0),
            ack(Tcu, 1, 1), // overtakes the TCU's only frame of step 1
            data(TCU, 1),   // turn 1
            step(2, 0),
            ack(Tcu, 2, 0), // turn 2
        ];
        let (seen, sent) = run_script(Plant, PLANT, script).await;
        assert_eq!(
            seen,
            [
                Seen::Turn(0),
                Seen::Frame(0, u32::from(TCU), 0),
                Seen::Frame(0, u32::from(TCU), 9),
                Seen::Turn(10),
                Seen::Frame(10, u32::from(TCU), 1),
                Seen::Turn(20),
            ]
        );
        // Each turn's acknowledgement counts the plant's one frame of it.
        assert_eq!(acks_sent(&sent), [(4, 0, 1), (7, 1, 1), (9, 2, 1)]);
    }

    /// A driver that runs a batch sends the SIM_Steps of several steps, each followed by
    /// its frames, before the first turn: the TCU takes every turn in order, each once the
    /// plant has acknowledged the step before, with the frames one step at a time gives.
    #[tokio::test(start_paused = true)]
    async fn a_batch_of_steps_sent_ahead_gives_the_tcu_each_turn_in_order() {
        use crate::lockstep::Participant::{Plant, Tcu};
        let script = vec![
            step(0, 0), // turn 0
            data(DRV, 0),
            step(1, 1),
            data(DRV, 1),
            step(2, 1),
            data(DRV, 2),
            data(PLANT, 0),
            ack(Plant, 0, 1), // turn 1
            data(PLANT, 1),
            ack(Plant, 1, 1), // turn 2
        ];
        let (seen, sent) = run_script(Tcu, TCU, script).await;
        assert_eq!(
            seen,
            [
                Seen::Turn(0),
                Seen::Frame(0, u32::from(DRV), 0),
                Seen::Frame(0, u32::from(PLANT), 0),
                Seen::Turn(10),
                Seen::Frame(10, u32::from(DRV), 1),
                Seen::Frame(10, u32::from(PLANT), 1),
                Seen::Turn(20),
            ]
        );
        assert_eq!(acks_sent(&sent), [(1, 0, 1), (8, 1, 1), (10, 2, 1)]);
    }

    /// The plant in a batch: its turns follow the TCU's acknowledgements, though every
    /// SIM_Step of the batch (and the driver's frames of later steps) came first.
    #[tokio::test(start_paused = true)]
    async fn a_batch_of_steps_sent_ahead_gives_the_plant_each_turn_in_order() {
        use crate::lockstep::Participant::{Plant, Tcu};
        let script = vec![
            step(0, 0),
            data(DRV, 0),
            step(1, 1),
            data(DRV, 1),
            step(2, 1),
            data(DRV, 2),
            data(TCU, 0),
            ack(Tcu, 0, 1), // turn 0
            data(TCU, 1),
            ack(Tcu, 1, 1), // turn 1
            data(TCU, 2),
            ack(Tcu, 2, 1), // turn 2
        ];
        let (seen, sent) = run_script(Plant, PLANT, script).await;
        assert_eq!(
            seen,
            [
                Seen::Turn(0),
                Seen::Frame(0, u32::from(DRV), 0),
                Seen::Frame(0, u32::from(TCU), 0),
                Seen::Turn(10),
                Seen::Frame(10, u32::from(DRV), 1),
                Seen::Frame(10, u32::from(TCU), 1),
                Seen::Turn(20),
            ]
        );
        assert_eq!(acks_sent(&sent), [(8, 0, 1), (10, 1, 1), (12, 2, 1)]);
    }

    /// The driver's `SIM_Step` n may overtake its frames of step n - 1 just as well.
    #[tokio::test(start_paused = true)]
    async fn a_step_that_overtakes_the_drivers_frames_waits_for_them() {
        use crate::lockstep::Participant::{Plant, Tcu};
        let script = vec![
            step(0, 0), // turn 0
            ack(Plant, 0, 0),
            step(1, 2),
            data(DRV, 0), // one of the two counted
            data(DRV, 1), // both: turn 1
            ack(Plant, 1, 1),
            data(PLANT, 1), // late, but SIM_Step 2 is not here yet either
            data(DRV, 2),
            step(2, 1), // turn 2
        ];
        let (seen, sent) = run_script(Tcu, TCU, script).await;
        assert_eq!(
            seen,
            [
                Seen::Turn(0),
                Seen::Frame(0, u32::from(DRV), 0),
                Seen::Frame(0, u32::from(DRV), 1),
                Seen::Turn(10),
                Seen::Frame(10, u32::from(DRV), 2),
                Seen::Frame(10, u32::from(PLANT), 1),
                Seen::Turn(20),
            ]
        );
        assert_eq!(acks_sent(&sent), [(1, 0, 1), (5, 1, 1), (9, 2, 1)]);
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
            Timer::Tokio,
            tokio::time::sleep(Duration::from_millis(995)),
            &mut |_, _| {},
        )
        .await;
        let mut n = 0;
        while rec.try_recv().is_some() {
            n += 1;
        }
        assert_eq!(n, 100);
        assert_eq!(stats.sent, 100);
    }

    /// A ticker whose cycle due at `slow_at` takes `work` of real CPU time.
    struct SlowOnce {
        inner: Ticker,
        slow_at: Timestamp,
        work: Duration,
    }
    impl Node for SlowOnce {
        fn handle_frame(&mut self, now: Timestamp, frame: &Frame) {
            self.inner.handle_frame(now, frame)
        }
        fn handle_timeout(&mut self, now: Timestamp) {
            if now == self.slow_at {
                let t = std::time::Instant::now();
                while t.elapsed() < self.work {
                    std::hint::spin_loop();
                }
            }
            self.inner.handle_timeout(now)
        }
        fn poll_transmit(&mut self) -> Option<Frame> {
            self.inner.poll_transmit()
        }
        fn poll_timeout(&self) -> Option<Timestamp> {
            self.inner.poll_timeout()
        }
    }

    #[tokio::test(start_paused = true)]
    async fn the_longest_cycle_work_is_measured_with_its_time() {
        let bus = InProcessBus::new();
        let mut port = bus.connect();
        let mut a = SlowOnce {
            inner: ticker(7, 10),
            slow_at: Duration::from_millis(50),
            work: Duration::from_millis(5),
        };
        let stats = realtime(
            &mut a,
            &mut port,
            Timer::Tokio,
            tokio::time::sleep(Duration::from_millis(95)),
            &mut |_, _| {},
        )
        .await;
        assert!(
            stats.max_cycle_work >= Duration::from_millis(5),
            "{stats:?}"
        );
        assert_eq!(stats.max_cycle_work_at, Duration::from_millis(50));
    }

    /// Raises an event with each frame it queues (as the TCU raises LossDetected with
    /// the TCU_Status reporting the fault), every 10 ms.
    struct Reporter(Ticker, usize);
    impl Node for Reporter {
        fn handle_frame(&mut self, now: Timestamp, f: &Frame) {
            self.0.handle_frame(now, f)
        }
        fn handle_timeout(&mut self, now: Timestamp) {
            let before = self.0.out.len();
            self.0.handle_timeout(now);
            self.1 += self.0.out.len() - before;
        }
        fn poll_transmit(&mut self) -> Option<Frame> {
            self.0.poll_transmit()
        }
        fn poll_timeout(&self) -> Option<Timestamp> {
            self.0.poll_timeout()
        }
        fn poll_event(&mut self) -> Option<Event> {
            self.1 = self.1.checked_sub(1)?;
            Some(Event {
                at: Duration::ZERO,
                kind: dct_core::EventKind::LinkEstablished { message: "X" },
            })
        }
    }

    /// Notes the wall clock as each frame goes out.
    struct Stamps(Vec<SystemTime>);
    impl Transport for Stamps {
        async fn send(&mut self, _: &Frame) -> Result<(), BusError> {
            self.0.push(SystemTime::now());
            Ok(())
        }
        async fn recv(&mut self) -> Result<Frame, BusError> {
            std::future::pending().await
        }
        fn name(&self) -> &str {
            "stamps"
        }
    }

    #[tokio::test(start_paused = true)]
    async fn an_event_is_stamped_before_the_frames_it_came_with_go_out() {
        let mut node = Reporter(ticker(7, 10), 0);
        let mut bus = Stamps(vec![]);
        let mut walls = vec![];
        realtime(
            &mut node,
            &mut bus,
            Timer::Tokio,
            tokio::time::sleep(Duration::from_millis(45)),
            &mut |_, wall| walls.push(wall),
        )
        .await;
        // Frames at 0, 10, 20, 30 and 40 ms, one event with each.
        assert_eq!((walls.len(), bus.0.len()), (5, 5));
        for (wall, sent) in walls.iter().zip(&bus.0) {
            // Stamped at the event's call, so not after its frame left: an event
            // written after the send (the stamp taken there) would be later.
            assert!(wall <= sent, "{wall:?} after {sent:?}");
        }
    }

    /// A side path that fails once, 5 ms in (a socket reporting a stored error).
    struct FailsOnce(bool);
    impl<N> Side<N> for FailsOnce {
        async fn recv(&mut self) -> Result<Vec<u8>, BusError> {
            if self.0 {
                return std::future::pending().await;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
            self.0 = true;
            Err(BusError::Closed)
        }
        fn deliver(&mut self, _: &mut N, _: Timestamp, _: &[u8]) {}
        fn flush(&mut self, _: &mut N) {}
    }

    #[tokio::test(start_paused = true)]
    async fn a_side_path_error_holds_no_cycle_back() {
        let bus = InProcessBus::new();
        let mut port = bus.connect();
        let mut a = ticker(7, 10);
        let stats = realtime_with(
            &mut a,
            &mut port,
            &mut FailsOnce(false),
            Timer::Tokio,
            tokio::time::sleep(Duration::from_millis(95)),
            &mut |_, _| {},
        )
        .await;
        assert_eq!(stats.receive_errors, 1);
        assert_eq!(stats.sent, 10);
        // A pause after the error (it was 20 ms) made the 10 ms cycle late by 15 ms.
        assert!(stats.max_lateness < Duration::from_millis(1), "{stats:?}");
    }
}
