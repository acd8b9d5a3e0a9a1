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
use std::time::Duration;
mod forged;
use forged::{instants, moved, next_counter, sample, Forger, Trace, END};

/// Raw DRV_Selector values the forged frames carry: P, R, N and SNA (not available).
const FORGED: [u8; 4] = [0, 1, 2, 15];

/// A copy of the driver's frame with `selector` and the next counter, protected again.
fn with_selector(selector: u8) -> impl Fn(&[u8]) -> Option<Frame> {
    move |d| {
        let mut m = DrvInputs::try_from(d).ok()?;
        m.set_drv_selector_raw_val(selector);
        let next = next_counter(m.drv_inputs_alive_counter());
        e2e::protect(&mut m, next);
        Some(Frame::from_frame(&m))
    }
}

/// The paper's upshift drive at 60 % pedal to `end`, with a forged frame at `at`
/// carrying `selector` when given; and the TCU's LeverUnconfirmed events (position).
fn drive(forge: Option<(Timestamp, u8)>, end: Duration) -> (Trace, Vec<&'static str>) {
    let (at, selector) = forge.unwrap_or((Duration::MAX, 0));
    let mut driver = Forger::new(
        ScriptedDriver::new(DriverScript::upshift(60.0)),
        at,
        u32::from(DrvInputs::RAW_ID),
        with_selector(selector),
    );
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
        trace.push(sample(&plant));
        while let Some(e) = tcu.poll_event() {
            if let EventKind::LeverUnconfirmed { position } = e.kind {
                unconfirmed.push(position);
            }
        }
    }
    if forge.is_some() {
        assert!(driver.sent(), "the forged frame went out");
    }
    (trace, unconfirmed)
}

#[test]
fn a_forged_lever_position_in_one_frame_does_not_move_the_car() {
    let (clean, none) = drive(None, END);
    assert!(
        none.is_empty(),
        "the driver's own lever moves are confirmed: {none:?}"
    );
    let mut failures = Vec::new();
    for at in instants(&clean) {
        for selector in FORGED {
            let (forged, unconfirmed) =
                drive(Some((Duration::from_millis(at as u64), selector)), END);
            let name = MessageSpec::by_id(DrvInputs::RAW_ID)
                .and_then(|m| m.signal("DRV_Selector"))
                .and_then(|s| s.choice_name(i64::from(selector)));
            if unconfirmed.iter().map(|p| Some(*p)).ne([name]) {
                failures.push(format!(
                    "selector {selector} at {at} ms: LeverUnconfirmed {unconfirmed:?}"
                ));
            }
            if let Some(how) = moved(&clean, &forged, at) {
                failures.push(format!("selector {selector} forged at {at} ms: {how}"));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
