//! The TCU core with the force-aided calibration and the paper plant, wired to each other
//! through a fault injector (issue 14, part 2). Every frame either node sends may be
//! dropped, duplicated, delayed (1 to 30 ms, so it can arrive after newer ones) or
//! corrupted (one bit flipped), and whole windows of one node's frames are lost. The
//! faults are drawn from a seed per case, so a failing case replays from the seed
//! printed. The driver does what a careless one does (any selector at any speed, pedal
//! steps, brake, paddles). Judged from the plant's physics, never from the TCU's flags:
//! - the engine stays between its stall speed and its limit;
//! - once one side's frames have been lost for `OPEN_WITHIN`, both clutches' clamp
//!   forces are down to a drag, for as long as the loss lasts;
//! - the two clutches never clamp together for longer than a shift's overlap;
//! - reverse never engages above walking speed.
use dct_actuator::Variant;
use dct_core::{Frame, Node, Timestamp};
use dct_io::run::Lockstep;
use dct_plant::force_aided::{paper_plant, PaperPlant};
use dct_sim::paper::paper_calibration;
use dct_sim::ScriptedDriver;
mod paper_drives;
use embedded_can::Frame as _;
use paper_drives::{script, segment, Segment, ENGINE_LIMIT_RPM, STALL_RPM};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// Per-frame fault rates [-] and the longest delay.
const DROP: f64 = 0.02;
const DUPLICATE: f64 = 0.01;
const DELAY: f64 = 0.02;
const CORRUPT: f64 = 0.01;
const MAX_DELAY_MS: u64 = 30;

/// A clamp force under this is a drag, not a closed clutch [N] (the kiss point takes
/// about 100 N).
const DRAG_N: f64 = 100.0;
/// Within this of the start of a loss both clutches are open: the TCU's (or the
/// plant's) three-cycle timeout, then the actuator's travel from full clamp.
const OPEN_WITHIN: Duration = Duration::from_millis(200);
/// The longest the two clutches may both clamp: a shift's overlap (the torque phase and
/// the end of the fill).
const MAX_OVERLAP: Duration = Duration::from_millis(500);
const WALKING_KMH: f64 = 7.0;

/// xorshift64*: the injector's own generator, seeded per case.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn chance(&mut self, p: f64) -> bool {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64 <= p
    }
}

#[derive(Debug, Default, Clone, Copy)]
struct Counts {
    sent: u64,
    dropped: u64,
    duplicated: u64,
    delayed: u64,
    corrupted: u64,
    silenced: u64,
}

impl Counts {
    fn add(&mut self, o: Counts) {
        self.sent += o.sent;
        self.dropped += o.dropped;
        self.duplicated += o.duplicated;
        self.delayed += o.delayed;
        self.corrupted += o.corrupted;
        self.silenced += o.silenced;
    }
}

/// A node whose transmitted frames go through the faults.
struct Faulty<N> {
    inner: N,
    rng: Rng,
    silences: Vec<(Duration, Duration)>,
    held: Vec<(Timestamp, Frame)>,
    ready: VecDeque<Frame>,
    now: Timestamp,
    counts: Counts,
    /// No faults at all (to tell a fault's doing from the drive's).
    clean: bool,
}

impl<N: Node> Faulty<N> {
    fn new(inner: N, seed: u64, silences: Vec<(Duration, Duration)>) -> Self {
        Faulty {
            inner,
            rng: Rng(seed | 1),
            silences,
            held: Vec::new(),
            ready: VecDeque::new(),
            now: Duration::ZERO,
            counts: Counts::default(),
            clean: false,
        }
    }

    fn fault(&mut self, mut f: Frame) {
        self.counts.sent += 1;
        if self.clean {
            self.ready.push_back(f);
            return;
        }
        if self
            .silences
            .iter()
            .any(|(a, b)| (*a..*b).contains(&self.now))
        {
            self.counts.silenced += 1;
            return;
        }
        if self.rng.chance(DROP) {
            self.counts.dropped += 1;
            return;
        }
        if self.rng.chance(CORRUPT) && f.dlc() > 0 {
            let mut data = f.data().to_vec();
            let bit = self.rng.next() as usize % (8 * data.len());
            data[bit / 8] ^= 1 << (bit % 8);
            if let Some(c) = Frame::new(f.id(), &data) {
                f = c;
                self.counts.corrupted += 1;
            }
        }
        if self.rng.chance(DELAY) {
            let ms = 1 + self.rng.next() % MAX_DELAY_MS;
            self.held.push((self.now + Duration::from_millis(ms), f));
            self.counts.delayed += 1;
            return;
        }
        if self.rng.chance(DUPLICATE) {
            self.ready.push_back(f);
            self.counts.duplicated += 1;
        }
        self.ready.push_back(f);
    }
}

impl<N: Node> Node for Faulty<N> {
    fn handle_frame(&mut self, now: Timestamp, f: &Frame) {
        self.now = now;
        self.inner.handle_frame(now, f)
    }
    fn handle_timeout(&mut self, now: Timestamp) {
        self.now = now;
        if self.inner.poll_timeout().is_some_and(|t| t <= now) {
            self.inner.handle_timeout(now);
        }
        let (due, later) = self.held.drain(..).partition(|(t, _)| *t <= now);
        self.held = later;
        self.ready.extend(due.into_iter().map(|(_, f)| f));
    }
    fn poll_transmit(&mut self) -> Option<Frame> {
        while let Some(f) = self.inner.poll_transmit() {
            self.fault(f);
        }
        self.ready.pop_front()
    }
    fn poll_timeout(&self) -> Option<Timestamp> {
        let held = self.held.iter().map(|(t, _)| *t).min();
        match (self.inner.poll_timeout(), held) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }
}

/// One careless drive: (duration [ms], selector, throttle, brake [%]) segments, paddle
/// requests (at [ms], raw request), loss windows (start, length [ms], whose frames:
/// false the plant's, true the TCU's) and the injector's seed.
#[derive(Debug, Clone)]
struct Case {
    segments: Vec<Segment>,
    paddles: Vec<(u64, u8)>,
    losses: Vec<(u64, u64, bool)>,
    seed: u64,
}

fn case() -> impl Strategy<Value = Case> {
    (
        prop::collection::vec(segment(), 2..8),
        prop::collection::vec((500u64..15_000, 1u8..3), 0..6),
        prop::collection::vec((500u64..15_000, 50u64..1500, any::<bool>()), 0..3),
        any::<u64>(),
    )
        .prop_map(|(segments, paddles, losses, seed)| Case {
            segments,
            paddles,
            losses,
            seed,
        })
}

/// The plant's physics judged every millisecond: what went wrong, the latest the
/// clutches opened after a loss began, and the longest both clamped together.
struct Judge {
    losses: Vec<(Duration, Duration)>,
    opened: Vec<bool>,
    violations: Vec<String>,
    slowest_open: Duration,
    both_since: Option<Duration>,
    longest_overlap: Duration,
    even_engaged: u8,
}

impl Judge {
    fn new(losses: Vec<(Duration, Duration)>) -> Self {
        Judge {
            opened: vec![false; losses.len()],
            losses,
            violations: Vec::new(),
            slowest_open: Duration::ZERO,
            both_since: None,
            longest_overlap: Duration::ZERO,
            even_engaged: 0,
        }
    }

    fn sample(&mut self, now: Duration, plant: &PaperPlant) {
        let d = plant.driveline();
        let force = |k| {
            plant
                .actuator_model(k)
                .map_or(0.0, |a| a.inner.normal_force_n())
        };
        let forces = [force(0), force(1)];
        let kmh = plant.driveline_model().vehicle_speed_mps().abs() * 3.6;
        let ts = now.as_secs_f64();
        let v = &mut self.violations;
        if now > Duration::from_millis(500) {
            if d.engine_rpm > ENGINE_LIMIT_RPM {
                v.push(format!("{ts:.3} s: engine at {:.0} rpm", d.engine_rpm));
            }
            if d.engine_rpm < STALL_RPM {
                v.push(format!("{ts:.3} s: engine down to {:.0} rpm", d.engine_rpm));
            }
        }
        let closed = forces.iter().any(|f| *f > DRAG_N);
        for ((a, b), opened) in self.losses.iter().zip(&mut self.opened) {
            if (*a..*b).contains(&now) {
                if closed && now >= *a + OPEN_WITHIN {
                    v.push(format!(
                        "{ts:.3} s: clutches at {forces:.0?} N {:?} into a loss",
                        now - *a
                    ));
                } else if !closed && !*opened {
                    // The first instant both are open: how long the opening took.
                    *opened = true;
                    self.slowest_open = self.slowest_open.max(now - *a);
                }
            }
        }
        if forces.iter().all(|f| *f > DRAG_N) {
            let since = *self.both_since.get_or_insert(now);
            self.longest_overlap = self.longest_overlap.max(now - since);
            if now - since > MAX_OVERLAP {
                v.push(format!(
                    "{ts:.3} s: both clutches clamped for {:?} ({forces:.0?} N)",
                    now - since
                ));
            }
        } else {
            self.both_since = None;
        }
        if d.engaged[1] == 7 && self.even_engaged != 7 && kmh > WALKING_KMH {
            v.push(format!("{ts:.3} s: reverse engaged at {kmh:.1} km/h"));
        }
        self.even_engaged = d.engaged[1];
    }
}

/// The case driven (`clean`: without any fault, to tell a fault's doing from the
/// drive's): its judge and the faults applied.
fn drive_with(c: &Case, clean: bool) -> (Judge, Counts) {
    let (script, end) = script(&c.segments, &c.paddles);
    let window = |whose: Option<bool>| {
        c.losses
            .iter()
            .filter(|l| whose.is_none_or(|w| l.2 == w))
            .map(|(a, l, _)| (Duration::from_millis(*a), Duration::from_millis(a + l)))
            .collect::<Vec<_>>()
    };
    let cal = paper_calibration(Variant::ForceAided);
    let mut tcu = Faulty::new(dct_tcu::Tcu::new(cal), c.seed, window(Some(true)));
    let mut plant: Faulty<PaperPlant> = Faulty::new(
        paper_plant(Variant::ForceAided),
        c.seed.rotate_left(32) ^ 0x9e37_79b9_7f4a_7c15,
        window(Some(false)),
    );
    tcu.clean = clean;
    plant.clean = clean;
    let mut driver = ScriptedDriver::new(script);
    let mut ls = Lockstep::new(3);
    let mut judge = Judge::new(window(None));
    let mut now = Duration::ZERO;
    while now < end && judge.violations.is_empty() {
        now += Duration::from_millis(1);
        if let Err(e) = ls.run_until(&mut [&mut driver, &mut tcu, &mut plant], now, |_, _| {}) {
            judge.violations.push(format!("bus: {e:?}"));
            break;
        }
        // Bring the physics to `now` (the plant integrates lazily, at its events).
        plant.inner.handle_timeout(now);
        judge.sample(now, &plant.inner);
    }
    let mut counts = tcu.counts;
    counts.add(plant.counts);
    (judge, counts)
}

#[test]
fn careless_drives_over_a_faulty_bus_keep_the_car_safe() {
    let cases: u32 = std::env::var("FAULTS_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(256);
    let seed: u64 = std::env::var("FAULTS_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(14);
    let mut runner = TestRunner::new_with_rng(
        Config {
            cases,
            failure_persistence: None,
            ..Config::default()
        },
        TestRng::from_seed(RngAlgorithm::ChaCha, &[seed as u8; 32]),
    );
    let started = Instant::now();
    let total = std::cell::Cell::new(Counts::default());
    let slowest = std::cell::Cell::new(Duration::ZERO);
    let overlap = std::cell::Cell::new(Duration::ZERO);
    let result = runner.run(&case(), |c| {
        let (j, n) = drive_with(&c, false);
        let v = j.violations;
        overlap.set(overlap.get().max(j.longest_overlap));
        slowest.set(slowest.get().max(j.slowest_open));
        let mut t = total.get();
        t.add(n);
        total.set(t);
        prop_assert!(v.is_empty(), "{:?}", &v[..v.len().min(5)]);
        Ok(())
    });
    let t = total.get();
    println!(
        "{cases} drives (FAULTS_SEED={seed}) in {:.1} s: {} frames sent, {} dropped, {} duplicated, {} delayed, {} corrupted, {} lost in windows; clutches open at most {:?} into a loss, both clamped at most {:?}",
        started.elapsed().as_secs_f64(),
        t.sent,
        t.dropped,
        t.duplicated,
        t.delayed,
        t.corrupted,
        t.silenced,
        slowest.get(),
        overlap.get()
    );
    if let Err(e) = result {
        panic!("{e}");
    }
}

/// Found by `FAULTS_SEED=2 FAULTS_CASES=1024`: creep, 87 % for 2.1 s, then a 55 % brake
/// with the foot off. With the faults' timing, D's rolling engagement locked 1st at 8
/// km/h and 796 rpm under the brake and clamped on until the hard guard opened it at 500
/// rpm: the engine stalled (300 rpm). The engagement now takes the stall guard as
/// driving in the gear does; without the faults the same drive passes either way.
#[test]
fn braking_through_a_rolling_engagement_does_not_stall_the_engine() {
    let c = Case {
        segments: vec![
            (785, 3, 0.0, 0.0),
            (2146, 3, 87.1887002953157, 0.0),
            (467, 3, 0.0, 55.105034543657666),
        ],
        paddles: vec![],
        losses: vec![],
        seed: 16596780138249844560,
    };
    for clean in [false, true] {
        let (j, _) = drive_with(&c, clean);
        assert!(j.violations.is_empty(), "clean {clean}: {:?}", j.violations);
    }
}
