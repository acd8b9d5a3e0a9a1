//! One forged DRV_Inputs frame that passes E2E profile 1 (a random frame does about once
//! in 256 × 15 / 2: an 8-bit CRC and a counter within the window) must not move the car.
//! In CI's cangen flood such a frame most likely said N in 4th at speed: the TCU went to
//! neutral and had 4th back 0.44 s later, a torque hole the driver never asked for. The frames here carry the counter the driver's next genuine frame will
//! (the one a receiver accepts), every lever position other than the driver's D, and
//! come in a steady gear and in the middle of an upshift. In M, one frame with a paddle
//! request the driver never made shifted: in 4th at 60 % pedal a forged Down took the car
//! to 3rd and a forged Up to 5th; in 3rd at 30 % an Up took it to 4th and a Down opened
//! the clutch holding 3rd for the downshift to 2nd.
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

/// A copy of the driver's frame with `change` made and the next counter, protected again.
fn driver_with(change: impl Fn(&mut DrvInputs)) -> impl Fn(&[u8]) -> Option<Frame> {
    move |d| {
        let mut m = DrvInputs::try_from(d).ok()?;
        change(&mut m);
        let next = next_counter(m.drv_inputs_alive_counter());
        e2e::protect(&mut m, next);
        Some(Frame::from_frame(&m))
    }
}

/// The driver's frame with paddle request `request` (raw DRV_ShiftRequest).
fn with_request(request: u8) -> impl Fn(&[u8]) -> Option<Frame> {
    driver_with(move |m| m.set_drv_shift_request_raw_val(request))
}

/// The driver's frame with lever position `selector` (raw DRV_Selector).
fn with_selector(selector: u8) -> impl Fn(&[u8]) -> Option<Frame> {
    driver_with(move |m| m.set_drv_selector_raw_val(selector))
}

/// `script` to `end`, with the frame `forge` makes from the driver's at `at` when given;
/// and what `report` takes from the TCU's events.
fn drive<F: Fn(&[u8]) -> Option<Frame>>(
    script: DriverScript,
    forge: Option<(Timestamp, F)>,
    end: Duration,
    report: fn(EventKind) -> Option<&'static str>,
) -> (Trace, Vec<&'static str>) {
    let forged = forge.is_some();
    let (at, forge) = match forge {
        Some((at, f)) => (at, Some(f)),
        None => (Duration::MAX, None),
    };
    let mut driver = Forger::new(
        ScriptedDriver::new(script),
        at,
        u32::from(DrvInputs::RAW_ID),
        move |d: &[u8]| forge.as_ref().and_then(|f| f(d)),
    );
    let mut tcu = dct_tcu::Tcu::new(paper_calibration(Variant::ForceAided));
    let mut plant: PaperPlant = paper_plant(Variant::ForceAided);
    let mut ls = Lockstep::new(3);
    let (mut trace, mut reported) = (Trace::new(), Vec::new());
    let mut now = Duration::ZERO;
    while now < end {
        now += Duration::from_millis(1);
        ls.run_until(&mut [&mut driver, &mut tcu, &mut plant], now, |_, _| {})
            .expect("the in-process bus");
        // Bring the physics to `now` (the plant integrates lazily, at its events).
        plant.handle_timeout(now);
        trace.push(sample(&plant));
        while let Some(e) = tcu.poll_event() {
            reported.extend(report(e.kind));
        }
    }
    if forged {
        assert!(driver.sent(), "the forged frame went out");
    }
    (trace, reported)
}

/// M from 0.5 s, `throttle` % from 1 s, and Up at 3, 5 and 7 s (4th by 9 s), to 12 s,
/// with a forged frame at `at` carrying `request` when given; and the TCU's
/// ShiftRequestUnconfirmed events (request).
fn drive_in_m(forge: Option<(Timestamp, u8)>, throttle: f64) -> (Trace, Vec<&'static str>) {
    let script = DriverScript {
        steps: vec![
            (Duration::ZERO, 0, 0.0, 0.0),
            (Duration::from_millis(500), 4, 0.0, 0.0),
            (Duration::from_millis(1000), 4, throttle, 0.0),
        ],
        paddles: [3000, 5000, 7000]
            .map(|ms| (Duration::from_millis(ms), 1))
            .to_vec(),
    };
    let forge = forge.map(|(at, request)| (at, with_request(request)));
    drive(script, forge, Duration::from_secs(12), |k| match k {
        EventKind::ShiftRequestUnconfirmed { request } => Some(request),
        _ => None,
    })
}

#[test]
fn a_forged_paddle_request_in_one_frame_does_not_shift() {
    let mut failures = Vec::new();
    for throttle in [30.0, 60.0] {
        let (clean, none) = drive_in_m(None, throttle);
        assert!(
            none.is_empty(),
            "the driver's own paddles are confirmed: {none:?}"
        );
        // Between the paddles, in 2nd or 3rd, and in the last gear.
        for at in [4000usize, 9000] {
            for (request, name) in [(1u8, "Up"), (2, "Down")] {
                let (forged, unconfirmed) =
                    drive_in_m(Some((Duration::from_millis(at as u64), request)), throttle);
                if unconfirmed != [name] {
                    failures.push(format!(
                        "{name} at {at} ms, {throttle} %: ShiftRequestUnconfirmed {unconfirmed:?}"
                    ));
                }
                if let Some(how) = moved(&clean, &forged, at) {
                    failures.push(format!("{name} at {at} ms, {throttle} %: {how}"));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// Raw DRV_Selector values the forged frames carry: P, R, N and SNA (not available).
const FORGED: [u8; 4] = [0, 1, 2, 15];

/// The paper's upshift drive at 60 % pedal to `end`, with a forged frame at `at`
/// carrying `selector` when given; and the TCU's LeverUnconfirmed events (position).
fn drive_in_d(forge: Option<(Timestamp, u8)>, end: Duration) -> (Trace, Vec<&'static str>) {
    let forge = forge.map(|(at, selector)| (at, with_selector(selector)));
    drive(DriverScript::upshift(60.0), forge, end, |k| match k {
        EventKind::LeverUnconfirmed { position } => Some(position),
        _ => None,
    })
}

#[test]
fn a_forged_lever_position_in_one_frame_does_not_move_the_car() {
    let (clean, none) = drive_in_d(None, END);
    assert!(
        none.is_empty(),
        "the driver's own lever moves are confirmed: {none:?}"
    );
    let mut failures = Vec::new();
    for at in instants(&clean) {
        for selector in FORGED {
            let (forged, unconfirmed) =
                drive_in_d(Some((Duration::from_millis(at as u64), selector)), END);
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
