//! A tester against the paper models in closed loop, judged from the plant's physics
//! and the TCU's commands: UDS 0x2F (InputOutputControlByIdentifier), a clutch
//! adjustment at a standstill in N; and 0x2E of the kiss point, which the fills then
//! aim at.
//! The tester is one more node on the lockstep bus, speaking ISO-TP (crate isotp) to
//! the TCU's diagnostic IDs; the driver sits in N at idle, then moves to D.
use dct_actuator::Variant;
#[allow(dead_code)] // each test file uses part of it
mod tester;

use dct_core::{Frame, Node, Timestamp};
use dct_io::run::Lockstep;
use dct_plant::force_aided::paper_plant;
use dct_sim::paper::paper_calibration;
use dct_sim::{DriverScript, ScriptedDriver};
use std::time::Duration;
use tester::{Req, Tester};

/// Selector raw values (DBC `DRV_Selector`).
const P: u8 = 0;
const N: u8 = 2;
const D: u8 = 3;

fn ms(n: u64) -> Duration {
    Duration::from_millis(n)
}

/// Samples of the plant: (t, odd shaft's gear, motor 1 angle [rad], clutch 1 normal
/// force [N], vehicle speed [m/s], engine rpm, the larger of the TCU's clutch position
/// targets [rad] in Position mode, else NaN, the TCU's odd-shaft gear target).
type Sample = (f64, u8, f64, f64, f64, f64, f64, u8);

/// The driver's `steps` (from, selector, throttle %, brake %); at 1 s the tester
/// unlocks and asks clutch 1's actuator to `angle_raw` x 0.01 rad.
fn run(
    steps: Vec<(Duration, u8, f64, f64)>,
    angle_raw: u16,
    end: Duration,
    present_until: Duration,
    extra: Vec<(Duration, Req)>,
) -> (Tester, Vec<Sample>) {
    let mut plan = vec![
        (ms(1000), Req::Raw(vec![0x10, 0x03])),
        (ms(1010), Req::Raw(vec![0x27, 0x01])),
        (ms(1020), Req::KeyForLastSeed),
    ];
    let [hi, lo] = angle_raw.to_be_bytes();
    plan.push((ms(1030), Req::Raw(vec![0x2F, 0x01, 0x24, 0x03, hi, lo])));
    plan.extend(extra);
    // TesterPresent every second keeps the extended session (S3 5 s) until
    // `present_until`.
    for s in 2..present_until.as_secs() {
        plan.push((Duration::from_secs(s), Req::Raw(vec![0x3E, 0x80])));
    }
    plan.sort_by_key(|(t, _)| *t);
    let script = DriverScript {
        steps,
        paddles: vec![],
    };
    let mut plant = paper_plant(Variant::ForceAided);
    let mut tcu = dct_tcu::Tcu::new(paper_calibration(Variant::ForceAided));
    let mut driver = ScriptedDriver::new(script);
    let mut tester = Tester::new(plan);
    let mut ls = Lockstep::new(4);
    let mut samples = Vec::new();
    let mut now = Duration::ZERO;
    let mut position = f64::NAN;
    let mut odd_target = 0;
    while now < end {
        now += ms(10);
        let sink = |_: Timestamp, f: &Frame| {
            let (id, data) = (embedded_can::Frame::id(f), embedded_can::Frame::data(f));
            if let Ok(dct_dbc::Messages::TcuGearCmd(g)) = dct_dbc::decode(id, data) {
                odd_target = g.tcu_odd_gear_target_raw_val();
            }
            if let Ok(dct_dbc::Messages::TcuClutchCmd(c)) = dct_dbc::decode(id, data) {
                // The larger of the two clutches' position targets, NaN for none.
                let c1 = matches!(c.tcu_c1_mode(), dct_dbc::TcuClutchCmdTcuC1Mode::Position);
                let c2 = matches!(c.tcu_c2_mode(), dct_dbc::TcuClutchCmdTcuC2Mode::Position);
                position = f64::NAN
                    .max(if c1 {
                        f64::from(c.tcu_c1_position_target())
                    } else {
                        f64::NAN
                    })
                    .max(if c2 {
                        f64::from(c.tcu_c2_position_target())
                    } else {
                        f64::NAN
                    });
            }
        };
        ls.run_until(
            &mut [&mut driver, &mut tcu, &mut plant, &mut tester],
            now,
            sink,
        )
        .expect("in-process bus");
        plant.handle_timeout(now);
        let d = plant.driveline();
        let a = &plant.actuator_model(0).expect("paper actuator").inner;
        samples.push((
            now.as_secs_f64(),
            d.engaged[0],
            a.motor_angle_rad(),
            a.normal_force_n(),
            plant.driveline_model().vehicle_speed_mps(),
            d.engine_rpm,
            position,
            odd_target,
        ));
    }
    (tester, samples)
}

fn at(samples: &[Sample], t: f64) -> Sample {
    *samples.iter().find(|s| s.0 >= t).expect("sampled")
}

#[test]
fn a_clutch_adjustment_in_n_frees_its_shaft_first_and_never_moves_the_car() {
    // P, D for a moment (1st engaged standing), N: the TCU keeps 1st preselected in N
    // for a quick launch. Then the adjustment: 10 rad (raw 1000 at 0.01 rad), 1.7 rad
    // past the kiss point; D at 4 s, and 20 % throttle.
    let steps = vec![
        (Duration::ZERO, P, 0.0, 0.0),
        (ms(300), D, 0.0, 0.0),
        (ms(600), N, 0.0, 0.0),
        (ms(4000), D, 0.0, 0.0),
        (ms(4500), D, 20.0, 0.0),
    ];
    let (tester, s) = run(steps, 1000, ms(6000), ms(6000), vec![]);
    assert_eq!(tester.answer(ms(1020), 0x27), [0x67, 0x02]);
    let ok = tester.answer(ms(1030), 0x2F);
    assert_eq!(ok[..4], [0x6F, 0x01, 0x24, 0x03], "{ok:02X?}");
    // Before: 1st on the odd shaft in N, the clutch open.
    let before = at(&s, 0.99);
    assert_eq!(before.1, 1, "1st preselected in N: {before:?}");
    assert!(before.3 < 1.0, "the clutch open in N: {before:?}");
    // Held at 10 rad with the shaft free, the clutch pressed, the car still.
    let held = at(&s, 3.5);
    assert_eq!(held.1, 0, "the odd shaft in neutral: {held:?}");
    assert!((held.2 - 10.0).abs() < 0.1, "motor at {:.3} rad", held.2);
    assert!(held.3 > 100.0, "the plates pressed: {:.0} N", held.3);
    let said = dct_sim::readme::number_after("the plates press with about");
    assert!(
        (held.3 - said).abs() < 0.1 * said,
        "README: about {said} N; this run {:.0} N",
        held.3
    );
    // Judged from the plant: the car never moved, and the engine kept idling.
    for x in s.iter().filter(|x| x.0 < 4.0) {
        assert!(x.4.abs() < 0.01, "the car moved: {x:?}");
        assert!(x.5 > 600.0, "the engine fell: {x:?}");
        // From the tester's request on, the clutch moves only once the shaft is free.
        // (Before it, D's creep presses it to the kiss point until N opens it again.)
        if x.0 >= 1.02 && x.1 != 0 {
            assert!(x.3 < 1.0, "clutch pressed with a gear on its shaft: {x:?}");
        }
    }
    // D ends the adjustment at the next control cycle: the plates are free 60 ms after
    // the move (the driver's two frames, the second confirming the lever; the TCU's
    // cycle; 30 ms of travel; measured 4.06 s).
    let d = at(&s, 4.06);
    assert!(d.3 < 1.0, "still pressed after D: {d:?}");
    // Handed back, the shaft stays in neutral (the TCU's own gear command) until the
    // clutch is open (under the 50 N interlock force): no gear is asked for under a
    // pressed clutch.
    for x in s.iter().filter(|x| x.0 >= 4.0 && x.0 < 4.3 && x.3 > 50.0) {
        assert_eq!(x.7, 0, "a gear asked for with the clutch pressed: {x:?}");
    }
    assert!(
        s.iter().any(|x| x.0 > 4.0 && x.0 < 4.5 && x.7 == 1),
        "1st asked for again after the hand-back"
    );
    // And the TCU engages and drives off.
    let after = at(&s, 5.9);
    assert!(
        after.4 > 0.5,
        "drove off in D after the adjustment: {after:?}"
    );
}

#[test]
fn an_adjustment_is_refused_outside_p_or_n_and_out_of_range() {
    // In D from 0.5 s, standing with no throttle.
    let extra = vec![
        (ms(1100), Req::Raw(vec![0x2F, 0x01, 0x24, 0x03, 0x0F, 0xA0])), // 40 rad
        (ms(1110), Req::Raw(vec![0x2F, 0x01, 0x24, 0x02])),             // freeze
        (ms(1120), Req::Raw(vec![0x2F, 0x01, 0x10, 0x03, 0x00, 0x00])), // EngineSpeed
        (ms(1130), Req::Raw(vec![0x2F, 0x01, 0x24, 0x03, 0x03])),       // short
    ];
    let steps = vec![(Duration::ZERO, P, 0.0, 0.0), (ms(500), D, 0.0, 0.0)];
    let (tester, s) = run(steps, 1000, ms(2000), ms(2000), extra);
    assert_eq!(
        tester.answer(ms(1030), 0x2F),
        [0x7F, 0x2F, 0x22],
        "refused in D"
    );
    assert_eq!(
        tester.answer(ms(1100), 0x2F),
        [0x7F, 0x2F, 0x31],
        "40 rad is out of range"
    );
    assert_eq!(
        tester.answer(ms(1110), 0x2F),
        [0x7F, 0x2F, 0x31],
        "freezeCurrentState"
    );
    assert_eq!(
        tester.answer(ms(1120), 0x2F),
        [0x7F, 0x2F, 0x31],
        "EngineSpeed is no control"
    );
    assert_eq!(tester.answer(ms(1130), 0x2F), [0x7F, 0x2F, 0x13], "length");
    assert!(
        s.iter().all(|x| x.2 < 9.0 || x.1 != 0),
        "no adjustment happened"
    );
}

#[test]
fn a_tester_that_goes_silent_loses_control_at_the_s3_timeout() {
    // N throughout; the last TesterPresent at 2 s: S3 ends the extended session at 7 s.
    let steps = vec![(Duration::ZERO, P, 0.0, 0.0), (ms(300), N, 0.0, 0.0)];
    let (_, s) = run(steps, 1000, ms(8000), ms(3000), vec![]);
    assert!(
        at(&s, 6.9).3 > 100.0,
        "held until the timeout: {:?}",
        at(&s, 6.9)
    );
    let released = at(&s, 7.1);
    assert!(released.3 < 1.0, "released at the S3 timeout: {released:?}");
    assert!(s.iter().all(|x| x.4.abs() < 0.01), "the car never moved");
}

/// Where the position ramps end [rad]: the smallest position target from `from` [s] on.
fn ramp_end(s: &[Sample], from: f64) -> f64 {
    s.iter()
        .filter(|x| x.0 >= from && !x.6.is_nan())
        .fold(f64::NAN, |m, x| m.min(x.6))
}

#[test]
fn a_written_kiss_point_moves_where_the_upshift_lets_the_clutch_go() {
    // N standing; at 1.6 s the kiss point 7.50 rad (raw 750) instead of the profile's
    // 8.29 (the run's 0x2F adjustment at 1.03 s is handed back at 1.5 s first); D at
    // 2 s and 25 % throttle: the 1 -> 2 upshift (about 6.8 s) lets the off-going
    // clutch go along a position ramp down to the kiss point, which ends 0.79 rad
    // sooner. (Nothing else in this run sends a position target.)
    let steps = |d: u64| {
        vec![
            (Duration::ZERO, P, 0.0, 0.0),
            (ms(300), N, 0.0, 0.0),
            (ms(d), D, 0.0, 0.0),
            (ms(d + 300), D, 25.0, 0.0),
        ]
    };
    let back = || (ms(1500), Req::Raw(vec![0x2F, 0x01, 0x24, 0x00]));
    let write = || (ms(1600), Req::Raw(vec![0x2E, 0x01, 0x30, 0x02, 0xEE]));
    let (tester, written) = run(steps(2000), 1000, ms(8000), ms(8000), vec![back(), write()]);
    assert_eq!(tester.answer(ms(1500), 0x2F)[..4], [0x6F, 0x01, 0x24, 0x00]);
    assert_eq!(tester.answer(ms(1600), 0x2E), [0x6E, 0x01, 0x30]);
    let (_, profile) = run(steps(2000), 1000, ms(8000), ms(8000), vec![back()]);
    let (a, b) = (ramp_end(&written, 1.7), ramp_end(&profile, 1.7));
    assert!(
        (b - a - 0.79).abs() < 0.06,
        "the release ramp ends at {a:.3} rad (written) vs {b:.3} (profile)"
    );
    // Both drive off and shift: the plates are where they are.
    assert!(at(&written, 7.9).4 > 3.0 && at(&profile, 7.9).4 > 3.0);
    // Written in D: refused.
    let (tester, _) = run(steps(500), 1000, ms(2000), ms(2000), vec![write()]);
    assert_eq!(tester.answer(ms(1600), 0x2E), [0x7F, 0x2E, 0x22]);
}

#[test]
fn entering_the_extended_session_again_locks_and_ends_the_adjustment() {
    // 10 03 again at 2 s: a session start locks SecurityAccess, and the adjustment,
    // which needs it, ends; the plates are free 50 ms later.
    let steps = vec![(Duration::ZERO, P, 0.0, 0.0), (ms(300), N, 0.0, 0.0)];
    let (_, s) = run(
        steps,
        1000,
        ms(3000),
        ms(3000),
        vec![(ms(2000), Req::Raw(vec![0x10, 0x03]))],
    );
    assert!(at(&s, 1.99).3 > 100.0, "held before: {:?}", at(&s, 1.99));
    assert!(
        at(&s, 2.06).3 < 1.0,
        "released after the relock: {:?}",
        at(&s, 2.06)
    );
}
