//! Whole drives with the paper plant (two force-aided actuators, 4-DOF driveline) in
//! closed loop with the TCU core (issue 4): launches to 100 km/h, braking to a stop,
//! kick-down, and manual mode with its refusals.
use dct_actuator::Variant;
use dct_sim::paper::{paper_calibration, run_script, Sample, Trace};
use dct_sim::DriverScript;
use std::time::Duration;

const P: u8 = 0;
const D: u8 = 3;
const M: u8 = 4;
const UP: u8 = 1;
const DOWN: u8 = 2;
// TCU_ShiftPhase and TCU_ShiftRefused raw values (DBC).
const FILL: u8 = 1;
const TORQUE: u8 = 2;
const INERTIA: u8 = 3;
const END: u8 = 4;
const LUG: u8 = 2;
const OVER_REV: u8 = 1;
const NOT_IN_MANUAL: u8 = 3;
const SHIFT_IN_PROGRESS: u8 = 4;
/// Engine band: the plant's idle speed (800 rpm, less the idle governor's droop when
/// the creeping clutch loads it: 41 rpm measured, 10 % allowed) to its 7000 rpm fuel
/// cut-off.
const IDLE_MIN_RPM: f64 = 0.9 * 800.0;
const REDLINE_RPM: f64 = 7000.0;
/// Torque both clutches may carry at once outside a torque phase [Nm]: a clutch at
/// its kiss point drags a little (1.6 Nm measured at the end of a fill); a tie-up, both
/// gears driving against each other, is the off-going clutch still holding the engine:
/// far more (27 Nm at the start of a full-throttle inertia phase before the off-going
/// release was made to end short of the kiss point).
const TIE_UP_NM: f64 = 10.0;

fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

fn run(steps: Vec<(Duration, u8, f64, f64)>, paddles: Vec<(Duration, u8)>, secs: u64) -> Trace {
    run_script(
        Variant::ForceAided,
        paper_calibration(Variant::ForceAided),
        DriverScript { steps, paddles },
        Duration::from_secs(secs),
        ms(5),
    )
    .expect("in-process bus")
}

/// Gears the TCU went through (TCU_GearActual), without repeats.
fn gears(s: &[Sample]) -> Vec<u8> {
    let mut g: Vec<u8> = Vec::new();
    for x in s {
        if g.last() != Some(&x.gear_actual) {
            g.push(x.gear_actual);
        }
    }
    g
}

fn kmh(s: &Sample) -> f64 {
    s.vehicle_mps * 3.6
}

/// Largest torque both clutches carry together outside torque phases, and when.
fn worst_tie_up(s: &[Sample]) -> (f64, f64) {
    let w = s
        .iter()
        .filter(|x| x.phase != TORQUE)
        .map(|x| {
            (
                x.clutch_torque_nm[0].abs().min(x.clutch_torque_nm[1].abs()),
                x.t,
            )
        })
        .fold((0.0, 0.0), |a, b| if b.0 > a.0 { b } else { a });
    if let Some(x) = s.iter().find(|x| x.t >= w.1) {
        eprintln!("worst overlap {:.1} Nm at {:.2} s: phase {}, gear {}->{}, forces {:.0?} N, torques {:.1?} Nm, engine {:.0} rpm, inputs {:.0?}",
            w.0, x.t, x.phase, x.gear_actual, x.gear_target, x.normal_force_n, x.clutch_torque_nm, x.engine_rpm, x.input_rpm);
    }
    w
}

fn after(tr: &Trace, t: f64) -> &[Sample] {
    let i = tr
        .samples
        .iter()
        .position(|s| s.t >= t)
        .unwrap_or(tr.samples.len());
    &tr.samples[i..]
}

fn launch(throttle: f64) -> Trace {
    run(
        vec![
            (ms(0), P, 0.0, 0.0),
            (ms(500), D, 0.0, 0.0),
            (ms(1000), D, throttle, 0.0),
        ],
        vec![],
        80,
    )
}

fn check_launch(throttle: f64, last_gear: u8) {
    let tr = launch(throttle);
    let t100 = tr.samples.iter().find(|s| kmh(s) >= 100.0).map(|s| s.t);
    let t100 = t100.unwrap_or_else(|| panic!("{throttle} %: 100 km/h not reached in 80 s"));
    let run = &tr.samples[..tr.samples.iter().position(|s| s.t >= t100).unwrap_or(0)];
    let g = gears(run);
    let expected: Vec<u8> = (0..=last_gear).collect();
    assert_eq!(
        g, expected,
        "{throttle} %: gears up to 100 km/h (at {t100:.1} s)"
    );
    let drive = after(&tr, 1.0);
    let lo = drive.iter().map(|s| s.engine_rpm).fold(f64::MAX, f64::min);
    let hi = drive.iter().map(|s| s.engine_rpm).fold(0.0, f64::max);
    assert!(
        lo >= IDLE_MIN_RPM && hi <= REDLINE_RPM,
        "{throttle} %: engine {lo:.0}..{hi:.0} rpm"
    );
    let (tie, at) = worst_tie_up(&tr.samples);
    assert!(
        tie < TIE_UP_NM,
        "{throttle} %: both clutches carry {tie:.1} Nm at {at:.2} s outside a torque phase"
    );
    println!("{throttle} %: 100 km/h at {t100:.1} s, gears {g:?}, engine {lo:.0}..{hi:.0} rpm, worst overlap outside torque phases {tie:.1} Nm");
}

#[test]
fn launch_to_100_kmh_at_25_percent_shifts_through_every_gear_in_order() {
    check_launch(25.0, 5);
}

#[test]
fn launch_to_100_kmh_at_full_throttle_shifts_through_every_gear_in_order() {
    check_launch(100.0, 3);
}

#[test]
fn braking_to_a_stop_downshifts_to_first_and_opens_before_the_engine_stalls() {
    // 40 % up to 5th or 6th, lift off (a lift-foot upshift may follow), then brake at
    // 30 % to a stop.
    let tr = run(
        vec![
            (ms(0), P, 0.0, 0.0),
            (ms(500), D, 0.0, 0.0),
            (ms(1000), D, 40.0, 0.0),
            (ms(30000), D, 0.0, 0.0),
            (ms(33000), D, 0.0, 30.0),
        ],
        vec![],
        50,
    );
    let braking = after(&tr, 33.0);
    let top = braking[0].gear_actual;
    assert!(top >= 5, "in gear {top} when braking starts");
    let g = gears(braking);
    let expected: Vec<u8> = (1..=top).rev().collect();
    assert_eq!(g, expected, "downshifts while braking");
    let stop = braking
        .iter()
        .find(|s| kmh(s) < 0.5)
        .expect("the car stops");
    let end = tr.samples.last().unwrap();
    assert_eq!(end.gear_actual, 1);
    assert!(
        end.normal_force_n.iter().all(|f| *f < 50.0),
        "clutches at standstill {:?} N",
        end.normal_force_n
    );
    // the engine never drops to the stall speed (300 rpm) and idles at the end
    let lo = braking
        .iter()
        .map(|s| s.engine_rpm)
        .fold(f64::MAX, f64::min);
    assert!(lo > 650.0, "engine down to {lo:.0} rpm while braking");
    assert!(
        (end.engine_rpm - 800.0).abs() < 50.0,
        "engine {:.0} rpm at standstill",
        end.engine_rpm
    );
    let (tie, at) = worst_tie_up(braking);
    assert!(
        tie < TIE_UP_NM,
        "both clutches carry {tie:.1} Nm at {at:.2} s"
    );
    // both clutches are open, for good, before the car has stopped
    let last_closed = braking
        .iter()
        .rev()
        .find(|s| s.normal_force_n.iter().any(|f| *f >= 50.0))
        .expect("a clutch was closed while braking");
    assert!(
        last_closed.t < stop.t,
        "a clutch closed at {:.2} s, car stopped at {:.2} s",
        last_closed.t,
        stop.t
    );
    let opened = &after(&tr, last_closed.t + 0.001)[0];
    assert!(
        opened.engine_rpm > 600.0,
        "opened at {:.0} rpm",
        opened.engine_rpm
    );
    println!("braking from gear {top}: {g:?}, clutches open at {:.2} s ({:.1} km/h, engine {:.0} rpm), stopped at {:.2} s, engine min {lo:.0} rpm",
        opened.t, kmh(opened), opened.engine_rpm, stop.t);
}

/// Phases of the shift that starts first at or after `t`, in order, and its span.
fn phases_from(tr: &Trace, t: f64) -> (Vec<u8>, f64, f64) {
    let s = after(tr, t);
    let i0 = s.iter().position(|x| x.phase != 0).expect("a shift");
    let len = s[i0..]
        .iter()
        .position(|x| x.phase == 0)
        .expect("the shift ends");
    let mut p: Vec<u8> = Vec::new();
    for x in &s[i0..i0 + len] {
        if p.last() != Some(&x.phase) {
            p.push(x.phase);
        }
    }
    (p, s[i0].t, s[i0 + len].t)
}

#[test]
fn kick_down_is_a_power_on_downshift_with_the_inertia_phase_first() {
    let tr = run(
        vec![
            (ms(0), P, 0.0, 0.0),
            (ms(500), D, 0.0, 0.0),
            (ms(1000), D, 20.0, 0.0),
            (ms(20000), D, 100.0, 0.0),
        ],
        vec![],
        23,
    );
    let before = after(&tr, 19.99)[0].gear_actual;
    assert!(before >= 3, "gear {before} before the kick-down");
    let (p, t0, t1) = phases_from(&tr, 20.0);
    let s = after(&tr, t1)[0];
    assert_eq!(s.gear_actual, before - 1, "kick-down target");
    assert_eq!(p, vec![FILL, INERTIA, TORQUE, END], "phase order");
    assert!(
        t0 - 20.0 < 0.35,
        "started {:.2} s after the pedal",
        t0 - 20.0
    );
    let hi = after(&tr, 20.0)
        .iter()
        .take_while(|x| x.t < t1)
        .map(|x| x.engine_rpm)
        .fold(0.0, f64::max);
    assert!(hi < REDLINE_RPM, "engine {hi:.0} rpm");
    let (tie, at) = worst_tie_up(&tr.samples);
    let x = after(&tr, at)[0];
    assert!(tie < TIE_UP_NM, "both clutches carry {tie:.1} Nm at {at:.2} s (phase {}, forces {:?}, torques {:?}, engine {:.0} inputs {:?})",
        x.phase, x.normal_force_n, x.clutch_torque_nm, x.engine_rpm, x.input_rpm);
    println!("kick-down {before} -> {}: starts {:.2} s after the pedal, takes {:.2} s, engine up to {hi:.0} rpm", before - 1, t0 - 20.0, t1 - t0);
}

/// Refusal shown within 20 ms (two TCU cycles) of a request at `t`.
fn refusal_after(tr: &Trace, t: f64) -> u8 {
    after(tr, t + 0.02)[0].refused
}

#[test]
fn manual_requests_are_honoured_within_a_shift_time_or_refused_with_a_reason() {
    let tr = run(
        vec![
            (ms(0), P, 0.0, 0.0),
            (ms(500), M, 0.0, 0.0),
            (ms(1000), M, 60.0, 0.0),
            (ms(16000), D, 60.0, 0.0),
        ],
        vec![
            (ms(1200), UP),    // standstill: 2nd would lug
            (ms(4000), UP),    // 1st at speed: to 2nd
            (ms(4300), UP),    // while that shift runs
            (ms(7000), UP),    // to 3rd
            (ms(12000), DOWN), // fast in 3rd: 2nd would over-rev
            (ms(16500), UP),   // in D
        ],
        18,
    );
    assert_eq!(refusal_after(&tr, 1.2), LUG);
    // One shift time: the calibrated phases (0.1 + 0.2 + 0.7 + 0.3 s) plus the
    // synchroniser's preselection (0.2 s) when the gear is not yet on the idle shaft.
    let shift_time = 1.5;
    for (t, to) in [(4.0, 2u8), (7.0, 3)] {
        let done = after(&tr, t)
            .iter()
            .find(|s| s.gear_actual == to)
            .map(|s| s.t - t);
        let done = done.unwrap_or_else(|| panic!("Up at {t} s never reached gear {to}"));
        assert!(
            done <= shift_time,
            "Up at {t} s: gear {to} after {done:.2} s"
        );
        assert_eq!(refusal_after(&tr, t), 0, "Up at {t} s");
        println!("Up at {t} s: gear {to} after {done:.2} s");
    }
    assert_eq!(refusal_after(&tr, 4.3), SHIFT_IN_PROGRESS);
    let s12 = after(&tr, 12.0)[0];
    assert_eq!(s12.gear_actual, 3);
    assert_eq!(
        refusal_after(&tr, 12.0),
        OVER_REV,
        "Down at {:.0} rpm",
        s12.engine_rpm
    );
    assert_eq!(
        after(&tr, 12.0)
            .iter()
            .take_while(|s| s.t < 15.9)
            .map(|s| s.gear_actual)
            .max(),
        Some(3)
    );
    assert_eq!(refusal_after(&tr, 16.5), NOT_IN_MANUAL);
    println!(
        "Down refused in 3rd at {:.0} km/h, {:.0} rpm",
        kmh(&s12),
        s12.engine_rpm
    );
}

#[test]
fn manual_down_request_is_honoured_with_the_gear_below_not_preselected() {
    let tr = run(
        vec![
            (ms(0), P, 0.0, 0.0),
            (ms(500), M, 0.0, 0.0),
            (ms(1000), M, 40.0, 0.0),
        ],
        vec![(ms(4000), UP), (ms(6500), DOWN)],
        9,
    );
    assert_eq!(after(&tr, 6.49)[0].gear_actual, 2);
    let done = after(&tr, 6.5)
        .iter()
        .find(|s| s.gear_actual == 1)
        .map(|s| s.t - 6.5)
        .expect("back in 1st");
    assert!(done <= 1.5, "Down honoured after {done:.2} s");
    assert_eq!(refusal_after(&tr, 6.5), 0);
}

#[test]
fn stop_and_go_at_40_percent_braking_keeps_the_engine_above_600_rpm() {
    // tools/scenarios/stop_and_go.yaml, one cycle: 30 % for 5 s, brake 40 % to a stop.
    let tr = run(
        vec![
            (ms(0), P, 0.0, 0.0),
            (ms(500), D, 0.0, 0.0),
            (ms(1000), D, 30.0, 0.0),
            (ms(6000), D, 0.0, 0.0),
            (ms(6500), D, 0.0, 40.0),
            (ms(11000), D, 0.0, 0.0),
        ],
        vec![],
        13,
    );
    let s = after(&tr, 6.0);
    let (lo, at) = s
        .iter()
        .map(|x| (x.engine_rpm, x.t))
        .fold((f64::MAX, 0.0), |a, b| if b.0 < a.0 { b } else { a });
    println!(
        "stop and go: gears {:?}, engine down to {lo:.0} rpm at {at:.2} s",
        gears(s)
    );
    assert!(lo > 600.0, "engine down to {lo:.0} rpm at {at:.2} s");
    assert_eq!(after(&tr, 10.8)[0].gear_actual, 1);
}
