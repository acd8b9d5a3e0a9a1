//! What the forged-frame tests share (`forged_lever.rs`, `forged_status.rs`): the plant's
//! physics sampled every millisecond, the node that forges the frame, the instants it is
//! forged at, and the comparison with the same drive without it.
use dct_core::{Frame, Node, Timestamp};
use dct_dbc::e2e;
use dct_plant::force_aided::PaperPlant;
use embedded_can::{Frame as _, Id};
use std::collections::VecDeque;
use std::time::Duration;

/// The forged frame follows a genuine one by this much (a flood frame between two).
pub const AFTER: Duration = Duration::from_millis(3);
/// How long after the forged frame the physics is compared.
pub const WATCH: Duration = Duration::from_secs(1);
/// Clamp forces may differ by this much from the clean drive [N]: none of the forged
/// frame may be acted on, so the physics is the same to rounding.
pub const FORCE_TOL_N: f64 = 1.0;
/// How long each drive (the paper's upshift at 60 % pedal) runs.
pub const END: Duration = Duration::from_secs(9);

/// Both clutches' clamp forces [N] and the engaged gears (odd, even) at one instant.
pub type Sample = ([f64; 2], [u8; 2]);
/// One sample per millisecond of a drive.
pub type Trace = Vec<Sample>;

pub fn sample(plant: &PaperPlant) -> Sample {
    let force = |k| {
        plant
            .actuator_model(k)
            .map_or(0.0, |a| a.inner.normal_force_n())
    };
    ([force(0), force(1)], plant.driveline().engaged)
}

/// The alive counter after `counter`: a forged frame with it is the one a receiver
/// accepts (the genuine frame that carries it next is then a repetition).
pub fn next_counter(counter: u8) -> u8 {
    (counter + 1) % (e2e::COUNTER_MAX + 1)
}

fn first(trace: &Trace, from: usize, pred: impl Fn(&Sample) -> bool) -> usize {
    (from..trace.len())
        .find(|k| pred(&trace[*k]))
        .expect("the instant in the clean drive")
}

/// The instants to forge at [ms], from the clean drive: 300 ms into the steady 2nd gear
/// after the 1 -> 2 upshift (the odd shaft's gear out), and the 2 -> 3 upshift's torque
/// phase (both clutches clamping).
pub fn instants(clean: &Trace) -> [usize; 2] {
    let second = first(clean, 1500, |(f, g)| {
        g[0] == 0 && g[1] == 2 && f[0] < 100.0 && f[1] > 1000.0
    });
    let steady = second + 300;
    let shift = first(clean, steady, |(f, g)| {
        g[0] == 3 && f[0] > 100.0 && f[1] > 100.0
    });
    assert!(
        shift + WATCH.as_millis() as usize <= clean.len(),
        "{steady} {shift}"
    );
    [steady, shift]
}

/// How the forged drive's physics left the clean one's within `WATCH` after `at` [ms],
/// or `None` when it did not.
pub fn moved(clean: &Trace, forged: &Trace, at: usize) -> Option<String> {
    let window = at..at + WATCH.as_millis() as usize;
    let (worst, k) = window
        .clone()
        .map(|k| {
            let d = (0..2)
                .map(|c| (forged[k].0[c] - clean[k].0[c]).abs())
                .fold(0.0, f64::max);
            (d, k)
        })
        .fold((0.0, at), |a, b| if b.0 > a.0 { b } else { a });
    let gears = window.clone().find(|k| forged[*k].1 != clean[*k].1);
    (worst > FORCE_TOL_N || gears.is_some()).then(|| {
        format!(
            "clamp forces {:.0?} N against {:.0?} N at {k} ms; gears {:?}",
            forged[k].0,
            clean[k].0,
            gears.map(|k| (k, forged[k].1, clean[k].1))
        )
    })
}

/// A node (the driver or the plant) with one forged frame `AFTER` its first frame of `id`
/// at or after `at`: `forge` makes it from that frame's data.
pub struct Forger<N: Node, F: Fn(&[u8]) -> Option<Frame>> {
    pub inner: N,
    pub at: Timestamp,
    pub id: u32,
    pub forge: F,
    pub forged: Option<(Timestamp, Frame)>,
    pub done: bool,
    out: VecDeque<Frame>,
}

impl<N: Node, F: Fn(&[u8]) -> Option<Frame>> Forger<N, F> {
    pub fn new(inner: N, at: Timestamp, id: u32, forge: F) -> Self {
        Forger {
            inner,
            at,
            id,
            forge,
            forged: None,
            done: false,
            out: VecDeque::new(),
        }
    }

    /// Whether the forged frame went out.
    pub fn sent(&self) -> bool {
        self.done && self.forged.is_none()
    }

    /// Takes what the inner node sent at `now` (also after bringing it to `now` from
    /// outside), forging from the first frame of `id`.
    pub fn take(&mut self, now: Timestamp) {
        while let Some(f) = self.inner.poll_transmit() {
            if !self.done && now >= self.at && raw_id(&f) == self.id {
                self.done = true;
                let forged = (self.forge)(f.data()).expect("a forgery of the node's own frame");
                self.forged = Some((now + AFTER, forged));
            }
            self.out.push_back(f);
        }
    }
}

impl<N: Node, F: Fn(&[u8]) -> Option<Frame>> Node for Forger<N, F> {
    fn handle_frame(&mut self, now: Timestamp, f: &Frame) {
        self.inner.handle_frame(now, f)
    }
    fn handle_timeout(&mut self, now: Timestamp) {
        if self.inner.poll_timeout().is_some_and(|t| t <= now) {
            self.inner.handle_timeout(now);
        }
        self.take(now);
        if let Some((_, f)) = self.forged.take_if(|(t, _)| *t <= now) {
            self.out.push_back(f);
        }
    }
    fn poll_transmit(&mut self) -> Option<Frame> {
        // The inner node answers frames too (the plant: not the frames forged here).
        while let Some(f) = self.inner.poll_transmit() {
            self.out.push_back(f);
        }
        self.out.pop_front()
    }
    fn poll_timeout(&self) -> Option<Timestamp> {
        let forged = self.forged.as_ref().map(|(t, _)| *t);
        match (self.inner.poll_timeout(), forged) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }
}

fn raw_id(f: &Frame) -> u32 {
    match f.id() {
        Id::Standard(s) => u32::from(s.as_raw()),
        Id::Extended(e) => e.as_raw(),
    }
}
