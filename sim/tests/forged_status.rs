//! One forged plant status frame that passes E2E profile 1 (a random frame on an ID does
//! about once in 1920) must not move the car. Before the TCU checked the speeds
//! (`dct_tcu::speed_check`), one `DCT_Status` with the plant's own gears but both shafts
//! at 8000 rpm, or one `ENG_Status` saying 200 rpm, in the 2 -> 3 upshift's torque phase
//! made the TCU end the shift wrongly: 0.3 s later the on-coming clutch was open where it
//! held 2227 N, and the engine 1822 rpm off. Before it checked the engine's torque, one
//! `ENG_Status` with the engine's speed but 400 Nm (or -300 Nm) in that torque phase
//! changed the off-going clutch's release (269 N where it held 242; open where it held
//! 662 N). A forged torque within 150 Nm of the engine's is acted on: the check's reach
//! (`dct_tcu::speed_check::ENGINE_TORQUE_REACH_NM`). And before a gear out without a
//! command needed two reports in a row (`dct_tcu::plausibility`), one `DCT_Status` with
//! both gears out in steady 2nd made the TCU open the clutch holding 2nd for a cycle
//! (2801 N where it held 3000 N). So did one `ACT1_Status` with the open clutch 1 at
//! its stop clamping 8000 N, through the interlock, before the TCU checked the clamp
//! force against the motor angle (`dct_tcu::force_check`), and one with it at 12 rad and
//! 3000 N (9 rad and 500 N), which that check allows, before a clamp on a clutch the TCU
//! holds open needed the next frame to repeat it (`force_check::clamp_unconfirmed`).
//!
//! The forged frames are copies of the plant's next frame with other speeds and the
//! counter its next genuine frame will carry (the one a receiver accepts), in steady 2nd
//! and in the torque phase. Judged from the plant's physics: both clutches' clamp forces
//! and the engaged gears are those of the same drive without the forged frame.
use dct_actuator::Variant;
use dct_core::{EventKind, Frame, Node, Timestamp};
use dct_dbc::{e2e, Act1Status, DctStatus, EngStatus};
use dct_io::run::Lockstep;
use dct_plant::force_aided::paper_plant;
use dct_sim::paper::paper_calibration;
use dct_sim::{DriverScript, ScriptedDriver};
use std::time::Duration;
mod forged;
use forged::{instants, moved, next_counter, sample, Forger, Trace, END};

/// A copy of a genuine frame with other speeds and the next counter, protected again.
type Forgery = Box<dyn Fn(&[u8]) -> Option<Frame>>;

/// DTC GearImplausible (C40200), as the TCU raises it.
const GEAR_IMPLAUSIBLE: u16 = 0xC402;

/// A copy of the plant's ENG_Status with `change` made and the next counter.
fn engine_with(d: &[u8], change: impl FnOnce(&mut EngStatus) -> Option<()>) -> Option<Frame> {
    let mut m = EngStatus::try_from(d).ok()?;
    change(&mut m)?;
    let c = next_counter(m.eng_status_alive_counter());
    e2e::protect(&mut m, c);
    Some(Frame::from_frame(&m))
}

fn engine_at(rpm: f32) -> impl Fn(&[u8]) -> Option<Frame> {
    move |d| engine_with(d, |m| m.set_eng_speed(rpm).ok())
}

fn engine_torque(nm: f32) -> impl Fn(&[u8]) -> Option<Frame> {
    move |d| engine_with(d, |m| m.set_eng_torque(nm).ok())
}

/// A copy of the plant's DCT_Status with `change` made and the next counter.
fn status_with(d: &[u8], change: impl FnOnce(&mut DctStatus) -> Option<()>) -> Option<Frame> {
    let mut m = DctStatus::try_from(d).ok()?;
    change(&mut m)?;
    let c = next_counter(m.dct_status_alive_counter());
    e2e::protect(&mut m, c);
    Some(Frame::from_frame(&m))
}

/// Both shafts at 8000 rpm, the plant's gears and output speed kept.
fn shafts_racing(d: &[u8]) -> Option<Frame> {
    status_with(d, |m| {
        m.set_dct_input_speed1_nearest(8000.0).ok()?;
        m.set_dct_input_speed2_nearest(8000.0).ok()
    })
}

/// Both shafts in neutral, the speeds kept (a gear out without a command).
fn gears_out(d: &[u8]) -> Option<Frame> {
    status_with(d, |m| {
        m.set_dct_odd_gear_engaged_raw_val(0);
        m.set_dct_even_gear_engaged_raw_val(0);
        Some(())
    })
}

/// Clutch 1's actuator at `angle` [rad] clamping `force` [N], the rest kept.
fn clutch1_clamping(angle: f32, force: f32) -> impl Fn(&[u8]) -> Option<Frame> {
    move |d| {
        let mut m = Act1Status::try_from(d).ok()?;
        m.set_act1_motor_angle(angle).ok()?;
        m.set_act1_normal_force(force).ok()?;
        let c = next_counter(m.act1_status_alive_counter());
        e2e::protect(&mut m, c);
        Some(Frame::from_frame(&m))
    }
}

/// The vehicle at 250 km/h, the rest kept.
fn vehicle_racing(d: &[u8]) -> Option<Frame> {
    status_with(d, |m| m.set_dct_vehicle_speed(250.0).ok())
}

/// The paper's upshift drive at 60 % pedal for `end`, with the forgery of `id` at `at`;
/// and the TCU's SpeedImplausible and ForceImplausible events (message), TorqueImplausible
/// ones ("ENG_Torque"), ClampUnconfirmed ones and GearImplausible DTCs raised.
fn drive<F: Fn(&[u8]) -> Option<Frame>>(
    at: Timestamp,
    id: u32,
    forge: F,
    end: Duration,
) -> (Trace, Vec<&'static str>) {
    let mut driver = ScriptedDriver::new(DriverScript::upshift(60.0));
    let mut tcu = dct_tcu::Tcu::new(paper_calibration(Variant::ForceAided));
    let mut plant = Forger::new(paper_plant(Variant::ForceAided), at, id, forge);
    let mut ls = Lockstep::new(3);
    let (mut trace, mut implausible) = (Trace::new(), Vec::new());
    let mut now = Duration::ZERO;
    while now < end {
        now += Duration::from_millis(1);
        ls.run_until(&mut [&mut driver, &mut tcu, &mut plant], now, |_, _| {})
            .expect("the in-process bus");
        // Bring the physics to `now` (the plant integrates lazily, at its events).
        plant.inner.handle_timeout(now);
        plant.take(now);
        trace.push(sample(&plant.inner));
        while let Some(e) = tcu.poll_event() {
            match e.kind {
                EventKind::SpeedImplausible { message, .. } => implausible.push(message),
                EventKind::TorqueImplausible { .. } => implausible.push("ENG_Torque"),
                EventKind::ForceImplausible { message, .. } => implausible.push(message),
                EventKind::ClampUnconfirmed { .. } => implausible.push("ClampUnconfirmed"),
                EventKind::DtcRaised { code, .. } if code == GEAR_IMPLAUSIBLE => {
                    implausible.push("GearImplausible")
                }
                _ => {}
            }
        }
    }
    if at < end {
        assert!(plant.sent(), "the forged frame went out");
    }
    (trace, implausible)
}

#[test]
fn a_forged_speed_in_one_status_frame_does_not_move_the_car() {
    let (clean, none) = drive(Duration::MAX, 0, engine_at(0.0), END);
    assert!(
        none.is_empty(),
        "the plant's own speeds are plausible: {none:?}"
    );
    let eng = u32::from(EngStatus::RAW_ID);
    let dct = u32::from(DctStatus::RAW_ID);
    let act1 = u32::from(Act1Status::RAW_ID);
    let forgeries: [(&str, u32, Forgery); 8] = [
        ("ENG_Speed 200 rpm", eng, Box::new(engine_at(200.0))),
        ("ENG_Speed 7600 rpm", eng, Box::new(engine_at(7600.0))),
        ("ENG_Torque 400 Nm", eng, Box::new(engine_torque(400.0))),
        ("ENG_Torque -300 Nm", eng, Box::new(engine_torque(-300.0))),
        (
            "both input shafts at 8000 rpm",
            dct,
            Box::new(shafts_racing),
        ),
        ("the vehicle at 250 km/h", dct, Box::new(vehicle_racing)),
        ("both gears out", dct, Box::new(gears_out)),
        (
            "clutch 1 clamping 8000 N at its open stop",
            act1,
            Box::new(clutch1_clamping(0.0, 8000.0)),
        ),
    ];
    let mut failures = Vec::new();
    for at in instants(&clean) {
        for (what, id, forge) in &forgeries {
            let (forged, implausible) = drive(Duration::from_millis(at as u64), *id, forge, END);
            if let Some(how) = moved(&clean, &forged, at) {
                failures.push(format!("{what} at {at} ms: {how}"));
            }
            let message = match (*id == eng, what.contains("Torque")) {
                (true, true) => "ENG_Torque",
                (true, false) => "ENG_Status",
                _ if *id == act1 => "ACT1_Status",
                _ if what.contains("gears") => "GearImplausible",
                _ => "DCT_Status",
            };
            if implausible != [message] {
                failures.push(format!(
                    "{what} at {at} ms: SpeedImplausible {implausible:?}"
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// A clamp force the motor angle allows (12 rad: the plates press from 8.3 rad) on the
/// clutch the TCU holds open, in one frame: it is not acted on until the next frame
/// repeats it, so the interlock does not open the clutch holding the gear. In the torque
/// phase clutch 1 is the on-coming one, commanded closed: its frame is acted on, and the
/// shift goes on as without it.
#[test]
fn a_forged_clamp_on_the_open_clutch_does_not_trip_the_interlock() {
    let (clean, _) = drive(Duration::MAX, 0, engine_at(0.0), END);
    let act1 = u32::from(Act1Status::RAW_ID);
    let mut failures = Vec::new();
    for (at, expected) in instants(&clean)
        .into_iter()
        .zip([&["ClampUnconfirmed"][..], &[]])
    {
        for (angle, force) in [(12.0, 3000.0), (9.0, 500.0)] {
            let (forged, events) = drive(
                Duration::from_millis(at as u64),
                act1,
                clutch1_clamping(angle, force),
                END,
            );
            if let Some(how) = moved(&clean, &forged, at) {
                failures.push(format!("{force} N at {angle} rad at {at} ms: {how}"));
            }
            if events != expected {
                failures.push(format!("{force} N at {angle} rad at {at} ms: {events:?}"));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
