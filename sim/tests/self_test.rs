//! UDS 0x31 ActuatorSelfTest against the paper plant in closed loop, with a tester
//! on the lockstep bus: healthy actuators pass with their travel times and currents,
//! a seized one (`plant --seized-actuator`) fails and sets DTC ActuatorSelfTestFailed;
//! judged against what the plant's actuators did.
#[allow(dead_code)] // each test file uses part of it
mod tester;

use dct_actuator::Variant;
use dct_plant::force_aided::{paper_plant_in, Condition};
use std::time::Duration;
use tester::{Req, Sample, Tester};

const P: u8 = 0;

fn ms(n: u64) -> Duration {
    Duration::from_millis(n)
}

/// One actuator's figures from the status record: (verdict, travel [ms], peak [A]).
type Figures = (u8, u16, f64);

/// Runs the self-test at 1.03 s with actuators seized as `seized`; then reads the
/// supported DTCs with their status (0x19 0A) at 6 s.
fn run(seized: [bool; 2]) -> (Tester, Vec<Sample>) {
    run_with(seized, vec![])
}

/// [`run`] with `extra` requests.
fn run_with(seized: [bool; 2], extra: Vec<(Duration, Req)>) -> (Tester, Vec<Sample>) {
    let mut plan = tester::unlock_at_1s();
    plan.push((ms(1030), Req::Raw(vec![0x31, 0x01, 0x02, 0x02])));
    plan.extend(extra);
    plan.push((ms(6000), Req::Raw(vec![0x19, 0x0A])));
    let vehicle = dct_vehicle::Vehicle::builtin();
    let condition = seized.map(|seized| Condition {
        seized,
        ..Condition::default()
    });
    let mut plant = paper_plant_in(&vehicle, Variant::ForceAided, condition);
    let steps = vec![(Duration::ZERO, P, 0.0)];
    let (_, tester, samples) = tester::run_paper(&mut plant, steps, plan, ms(6100));
    tester::assert_car_held(&samples);
    (tester, samples)
}

/// The final answer to the start: both actuators' figures, and when it came.
fn figures(t: &Tester) -> ([Figures; 2], Duration) {
    let answers = tester::answers_to(t, 0x31, ms(1030));
    assert_eq!(answers[0], (ms(1030), vec![0x7F, 0x31, 0x78]));
    let (at, last) = answers.last().expect("an answer").clone();
    assert_eq!(last[..5], [0x71, 0x01, 0x02, 0x02, 0x00], "{answers:02X?}");
    assert_eq!(last.len(), 5 + 10, "{last:02X?}");
    let of = |r: &[u8]| -> Figures {
        (
            r[0],
            u16::from_be_bytes([r[1], r[2]]),
            f64::from(u16::from_be_bytes([r[3], r[4]])) * 0.01,
        )
    };
    ([of(&last[5..10]), of(&last[10..15])], at)
}

/// The status byte of DTC 090000 in the answer to the 0x19 0A sent at `at`.
fn self_test_dtc_status(t: &Tester, at: Duration) -> u8 {
    let (_, r) = tester::answers_to(t, 0x19, at)
        .first()
        .cloned()
        .expect("an answer to 19 0A");
    r[3..]
        .chunks(4)
        .find(|c| c[..3] == [0x09, 0x00, 0x00])
        .map(|c| c[3])
        .expect("DTC 090000 listed")
}

#[test]
fn healthy_actuators_pass_with_their_travel_times_and_currents() {
    let (t, s) = run([false; 2]);
    let (f, at) = figures(&t);
    eprintln!("self-test: {f:?}, answered at {at:?}");
    for (k, (verdict, travel, peak)) in f.into_iter().enumerate() {
        assert_eq!(verdict, 0, "actuator {}: {f:?}", k + 1);
        assert!(
            (80..=300).contains(&travel),
            "actuator {}: {travel} ms",
            k + 1
        );
        assert!(peak > 4.0 && peak <= 8.5, "actuator {}: {peak} A", k + 1);
        // The plant's motor really went to the test angle and back.
        let max = s.iter().map(|x| x.angle_rad[k]).fold(0.0, f64::max);
        assert!((max - 12.0).abs() < 0.3, "actuator {}: {max} rad", k + 1);
    }
    assert!(s
        .last()
        .is_some_and(|x| x.angle_rad.iter().all(|a| *a < 0.5)));
    assert!(at < ms(2500), "{at:?}");
    // Tested and passed: no status bit left.
    assert_eq!(self_test_dtc_status(&t, ms(6000)), 0x00);
}

#[test]
fn a_seized_actuator_fails_and_sets_its_dtc() {
    let (t, s) = run([false, true]);
    let (f, _) = figures(&t);
    eprintln!("self-test: {f:?}");
    assert_eq!(f[0].0, 0, "{f:?}");
    // Verdict 1: it never reached the test angle; its motor stalled at the limit.
    assert_eq!(f[1].0, 1, "{f:?}");
    assert!(f[1].2 > 7.5, "{f:?}");
    let moved = s.iter().map(|x| x.angle_rad[1].abs()).fold(0.0, f64::max);
    assert!(moved < 0.01, "the seized actuator moved {moved} rad");
    // testFailed, this cycle, pending, confirmed, since the last clear, the lamp.
    assert_eq!(self_test_dtc_status(&t, ms(6000)), 0xAF);
}

#[test]
fn moving_the_selector_aborts_the_self_test_without_a_verdict() {
    // D at 1.1 s, actuator 1 on its way out: NRC 0x22 to the start, the DTC untested.
    let mut plan = tester::unlock_at_1s();
    plan.push((ms(1030), Req::Raw(vec![0x31, 0x01, 0x02, 0x02])));
    plan.push((ms(2000), Req::Raw(vec![0x19, 0x0A])));
    let vehicle = dct_vehicle::Vehicle::builtin();
    let mut plant = paper_plant_in(&vehicle, Variant::ForceAided, [Condition::default(); 2]);
    let steps = vec![(Duration::ZERO, P, 0.0), (ms(1100), 3, 0.0)];
    let (_, t, _) = tester::run_paper(&mut plant, steps, plan, ms(2100));
    let answers = tester::answers_to(&t, 0x31, ms(1030));
    assert_eq!(answers.len(), 2, "{answers:02X?}");
    assert_eq!(answers[1].1, [0x7F, 0x31, 0x22]);
    assert!(answers[1].0 <= ms(1120), "{answers:02X?}");
    // testNotCompletedSinceLastClear and ...ThisOperationCycle only.
    assert_eq!(self_test_dtc_status(&t, ms(2000)), 0x50);
}

#[test]
fn with_dtc_setting_off_a_failed_self_test_changes_no_dtc() {
    // ControlDTCSetting off before the start, on again after the run: the record and
    // the DIDs say actuator 2 failed, the DTC stays untested (0x50), as ISO 14229-1
    // says for what a monitor finds while the setting is off.
    let off = (ms(1025), Req::Raw(vec![0x85, 0x02]));
    let on = (ms(5000), Req::Raw(vec![0x85, 0x01]));
    let (t, _) = run_with([false, true], vec![off, on]);
    assert_eq!(tester::answers_to(&t, 0x85, ms(1025))[0].1, [0xC5, 0x02]);
    let (f, _) = figures(&t);
    assert_eq!(f[1].0, 1, "{f:?}");
    assert_eq!(self_test_dtc_status(&t, ms(6000)), 0x50);
}
