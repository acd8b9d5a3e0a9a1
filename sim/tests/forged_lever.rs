//! One forged DRV_Inputs frame that passes E2E profile 1 (a random frame does about once
//! in 256 × 15 / 2: an 8-bit CRC and a counter within the window) must not move the car.
//! In CI's cangen flood such a frame most likely said N in 4th at speed: the TCU went to
//! neutral and had 4th back 0.44 s later, a torque hole the driver never asked for. The frames here carry the counter the driver's next genuine frame will
//! (the one a receiver accepts), every lever position other than the driver's D, and
//! come in a steady gear and in the middle of an upshift.
//!
//! Judged from the plant's physics: both clutches' clamp forces and the engaged gears
//! must be those of the same drive without the forged frame.
use dct_actuator::Variant;
use dct_core::{EventKind, Frame, Node, Timestamp};
use dct_dbc::{e2e, DrvInputs, MessageSpec};
use dct_io::run::Lockstep;
use dct_plant::force_aided::{paper_plant, PaperPlant};
use dct_sim::paper::paper_calibration;
use dct_sim::{DriverScript, ScriptedDriver};
use embedded_can::Frame as _;
use std::collections::VecDeque;
use std::time::Duration;

/// Raw DRV_Selector values the forged frames carry: P, R, N and SNA (not available).
const FORGED: [u8; 4] = [0, 1, 2, 15];
/// The forged frame follows a genuine one by this much (a flood frame between two).
const AFTER: Duration = Duration::from_millis(3);
/// How long after the forged frame the physics is compared [s].
const WATCH: Duration = Duration::from_secs(1);
/// Clamp forces may differ by this much from the clean drive [N]: none of the forged
/// frame may be acted on, so the physics is the same to rounding.
const FORCE_TOL_N: f64 = 1.0;

/// The scripted driver, with one forged frame `AFTER` its first frame at or after
/// `at`: a copy of that frame with `selector` and the next counter, protected again.
struct Forger {
    driver: ScriptedDriver,
    at: Timestamp,
    selector: u8,
    forged: Option<(Timestamp, Frame)>,
    done: bool,
    out: VecDeque<Frame>,
}

impl Node for Forger {
    fn handle_frame(&mut self, now: Timestamp, f: &Frame) {
        self.driver.handle_frame(now, f)
    }
    fn handle_timeout(&mut self, now: Timestamp) {
        if self.driver.poll_timeout().is_some_and(|t| t <= now) {
            self.driver.handle_timeout(now);
        }
        while let Some(f) = self.driver.poll_transmit() {
            if !self.done && now >= self.at {
                self.done = true;
                let mut m = DrvInputs::try_from(f.data()).expect("the driver's own frame");
                m.set_drv_selector_raw_val(self.selector);
                let next = (m.drv_inputs_alive_counter() + 1) % (e2e::COUNTER_MAX + 1);
                e2e::protect(&mut m, next);
                self.forged = Some((now + AFTER, Frame::from_frame(&m)));
            }
            self.out.push_back(f);
        }
        if let Some((_, f)) = self.forged.take_if(|(t, _)| *t <= now) {
            self.out.push_back(f);
        }
    }
    fn poll_transmit(&mut self) -> Option<Frame> {
        self.out.pop_front()
    }
    fn poll_timeout(&self) -> Option<Timestamp> {
        let forged = self.forged.as_ref().map(|(t, _)| *t);
        match (self.driver.poll_timeout(), forged) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }
}

/// What the plant did every millisecond: both clamp forces [N] and the engaged gears.
type Trace = Vec<([f64; 2], [u8; 2])>;

/// The paper's upshift drive at 60 % pedal to `end`, with a forged frame at `at`
/// carrying `selector` when given; and the TCU's LeverUnconfirmed events (position).
fn drive(forge: Option<(Timestamp, u8)>, end: Duration) -> (Trace, Vec<&'static str>) {
    let (at, selector) = forge.unwrap_or((Duration::MAX, 0));
    let mut driver = Forger {
        driver: ScriptedDriver::new(DriverScript::upshift(60.0)),
        at,
        selector,
        forged: None,
        done: false,
        out: VecDeque::new(),
    };
    let mut tcu = dct_tcu::Tcu::new(paper_calibration(Variant::ForceAided));
    let mut plant: PaperPlant = paper_plant(Variant::ForceAided);
    let mut ls = Lockstep::new(3);
    let mut trace = Trace::new();
    let mut unconfirmed = Vec::new();
    let mut now = Duration::ZERO;
    while now < end {
        now += Duration::from_millis(1);
        ls.run_until(&mut [&mut driver, &mut tcu, &mut plant], now, |_, _| {})
            .expect("the in-process bus");
        // Bring the physics to `now` (the plant integrates lazily, at its events).
        plant.handle_timeout(now);
        let force = |k| {
            plant
                .actuator_model(k)
                .map_or(0.0, |a| a.inner.normal_force_n())
        };
        trace.push(([force(0), force(1)], plant.driveline().engaged));
        while let Some(e) = tcu.poll_event() {
            if let EventKind::LeverUnconfirmed { position } = e.kind {
                unconfirmed.push(position);
            }
        }
    }
    if forge.is_some() {
        assert!(
            driver.done && driver.forged.is_none(),
            "the forged frame went out"
        );
    }
    (trace, unconfirmed)
}

/// The first millisecond from `from` at which `pred` holds in the clean drive.
fn first(trace: &Trace, from: usize, pred: impl Fn(&([f64; 2], [u8; 2])) -> bool) -> usize {
    (from..trace.len())
        .find(|k| pred(&trace[*k]))
        .expect("the instant in the clean drive")
}

#[test]
fn a_forged_lever_position_in_one_frame_does_not_move_the_car() {
    let end = Duration::from_secs(9);
    let (clean, none) = drive(None, end);
    assert!(
        none.is_empty(),
        "the driver's own lever moves are confirmed: {none:?}"
    );
    // Instants from the clean drive [ms]: 300 ms into the steady 2nd gear after the
    // 1 -> 2 upshift (odd shaft's gear out), and the middle of the 2 -> 3 upshift (both
    // clutches clamping: the torque phase).
    let second = first(&clean, 1500, |(f, g)| {
        g[0] == 0 && g[1] == 2 && f[0] < 100.0 && f[1] > 1000.0
    });
    let steady = second + 300;
    let shift = first(&clean, steady, |(f, g)| {
        g[0] == 3 && f[0] > 100.0 && f[1] > 100.0
    });
    assert!(
        steady < 8000 && shift + (WATCH.as_millis() as usize) < clean.len(),
        "{steady} {shift}"
    );
    let mut failures = Vec::new();
    for at in [steady, shift] {
        for selector in FORGED {
            let (forged, unconfirmed) =
                drive(Some((Duration::from_millis(at as u64), selector)), end);
            let name = MessageSpec::by_id(DrvInputs::RAW_ID)
                .and_then(|m| m.signal("DRV_Selector"))
                .and_then(|s| s.choice_name(i64::from(selector)));
            if unconfirmed.iter().map(|p| Some(*p)).ne([name]) {
                failures.push(format!(
                    "selector {selector} at {at} ms: LeverUnconfirmed {unconfirmed:?}"
                ));
            }
            let window = at..at + WATCH.as_millis() as usize;
            let worst = window
                .clone()
                .map(|k| {
                    let d = (0..2)
                        .map(|c| (forged[k].0[c] - clean[k].0[c]).abs())
                        .fold(0.0, f64::max);
                    (d, k)
                })
                .fold((0.0, 0), |a, b| if b.0 > a.0 { b } else { a });
            let gears = window.clone().find(|k| forged[*k].1 != clean[*k].1);
            if worst.0 > FORCE_TOL_N || gears.is_some() {
                failures.push(format!(
                    "selector {selector} forged at {at} ms: clamp forces {:.0?} N against {:.0?} N at {} ms; gears {:?}",
                    forged[worst.1].0,
                    clean[worst.1].0,
                    worst.1,
                    gears.map(|k| (k, forged[k].1, clean[k].1))
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
