//! Single-process runs of the whole system in virtual time.
//!
//! A [`ScriptedDriver`] node plays the DRIVER of the DBC (the role of the python-can
//! script on a real bus) from a [`Drive`]: a hand-built [`DriverScript`] or a scenario
//! file ([`scenario::Scenario`], tools/scenarios/*.yaml), and [`run_scenario`] steps it
//! with a TCU and a plant over the in-process bus in lockstep, handing every frame to a
//! sink (a candump log, a test). The frames are the same as on vcan0; only the
//! transport and the clock differ.
#![forbid(unsafe_code)]

pub mod analysis;
pub mod paper;
pub mod readme;
pub mod scenario;
pub mod serve;
pub mod sweep;

use dct_core::{Frame, Node, Timestamp};
use dct_dbc::e2e::{self, AliveCounter};
use dct_dbc::DrvInputs;
use dct_io::run::Lockstep;
use dct_io::BusError;
use std::collections::VecDeque;
use std::time::Duration;

/// A timeline of driver inputs: selector, throttle and brake from given instants.
#[derive(Debug, Clone)]
pub struct DriverScript {
    /// (from, selector raw value as in the DBC, throttle %, brake %), sorted by time.
    pub steps: Vec<(Duration, u8, f64, f64)>,
    /// Paddle requests (instant, DBC `DRV_ShiftRequest` raw value: 1 Up, 2 Down), each
    /// held for [`PADDLE_HOLD`].
    pub paddles: Vec<(Duration, u8)>,
}

/// How long a scripted paddle request is held on the bus (ten `DRV_Inputs` frames).
pub const PADDLE_HOLD: Duration = Duration::from_millis(100);

impl DriverScript {
    /// The paper's manoeuvre: P, then D at 0.5 s, then `throttle` % from 1.0 s.
    pub fn upshift(throttle_pct: f64) -> Self {
        DriverScript {
            steps: vec![
                (Duration::ZERO, 0, 0.0, 0.0),
                (Duration::from_millis(500), 3, 0.0, 0.0),
                (Duration::from_millis(1000), 3, throttle_pct, 0.0),
            ],
            paddles: Vec::new(),
        }
    }

    /// Paddle request held at `t` (0 = none).
    fn paddle_at(&self, t: Duration) -> u8 {
        self.paddles
            .iter()
            .find(|(at, _)| *at <= t && t < *at + PADDLE_HOLD)
            .map_or(0, |(_, r)| *r)
    }

    fn at(&self, t: Duration) -> (u8, f64, f64) {
        let mut cur = (0, 0.0, 0.0);
        for (from, sel, thr, brk) in &self.steps {
            if *from <= t {
                cur = (*sel, *thr, *brk);
            }
        }
        cur
    }
}

/// What a driver puts on the bus: the `DRV_Inputs` frame due at an instant.
pub trait Drive {
    /// The frame due at `now` (a multiple of its cycle time), E2E signals left 0.
    fn frame_at(&self, now: Timestamp) -> DrvInputs;
    /// The instant of the last frame, after which the driver sends nothing (a
    /// scenario's final frame, as `dct-replay` stops); `None`: it never stops.
    fn last_frame(&self) -> Option<Timestamp> {
        None
    }
}

impl Drive for DriverScript {
    fn frame_at(&self, now: Timestamp) -> DrvInputs {
        let (sel, thr, brk) = self.at(now);
        let mut m = DrvInputs::zeroed();
        m.set_drv_selector_raw_val(sel);
        // Scripts are checked against the DBC ranges when they are built; saturate anyway.
        let _ = m.set_drv_throttle_pedal_saturating(thr);
        let _ = m.set_drv_brake_pedal_saturating(brk);
        m.set_drv_shift_request_raw_val(self.paddle_at(now));
        m
    }
}

/// The DRIVER node: sends `DRV_Inputs` at its DBC cycle time.
pub struct ScriptedDriver<S: Drive = DriverScript> {
    script: S,
    next: Timestamp,
    done: bool,
    counter: AliveCounter,
    tx: VecDeque<Frame>,
}

impl<S: Drive> ScriptedDriver<S> {
    pub fn new(script: S) -> Self {
        ScriptedDriver {
            script,
            next: Timestamp::ZERO,
            done: false,
            counter: AliveCounter::default(),
            tx: VecDeque::new(),
        }
    }
}

impl<S: Drive> Node for ScriptedDriver<S> {
    fn handle_frame(&mut self, _now: Timestamp, _frame: &Frame) {}

    fn handle_timeout(&mut self, now: Timestamp) {
        if self.done || now < self.next {
            return;
        }
        while self.next <= now {
            self.next += DrvInputs::CYCLE;
        }
        let mut m = self.script.frame_at(now);
        e2e::protect(&mut m, self.counter.next_value());
        self.tx.push_back(Frame::from_frame(&m));
        self.done = self.script.last_frame().is_some_and(|end| now >= end);
    }

    fn poll_transmit(&mut self) -> Option<Frame> {
        self.tx.pop_front()
    }

    fn poll_timeout(&self) -> Option<Timestamp> {
        (!self.done).then_some(self.next)
    }
}

/// Runs driver, TCU and plant (in that order) in lockstep until `duration`.
pub fn run_scenario<P: Node>(
    script: impl Drive,
    tcu: &mut dct_tcu::Tcu,
    plant: &mut P,
    duration: Duration,
    sink: impl FnMut(Timestamp, &Frame),
) -> Result<(), BusError> {
    let mut driver = ScriptedDriver::new(script);
    let mut ls = Lockstep::new(3);
    ls.run_until(&mut [&mut driver, tcu, plant], duration, sink)
}
