//! Whole drives with the paper plant (two force-aided actuators, 4-DOF driveline) in
//! closed loop with the TCU core (issue 4): launches to 100 km/h, braking to a stop,
//! kick-down, and manual mode with its refusals.
//!
//! The drives that have a scenario file run from it (tools/scenarios/*.yaml, read at
//! test time, the same timeline `dct-replay` plays on vcan0): the launches
//! (paper_upshift, full_throttle_launch, driven on to 80 s), stop and go, and manual
//! mode (manual_refusals, manual_downshift). Braking from 5th to a stop (50 s) and the
//! kick-down from a 20 % cruise (23 s) stay hand-built [`DriverScript`]s: a file would
//! add their length to every real-time run of the scenarios on vcan0.
use dct_actuator::Variant;
use dct_dbc::{
    DrvInputsDrvSelector as Selector, TcuStatusTcuShiftPhase as Phase,
    TcuStatusTcuShiftRefused as Refused,
};
use dct_sim::paper::{paper_calibration, run_script, Sample, Trace};
use dct_sim::scenario::Scenario;
use dct_sim::{Drive, DriverScript};
use std::time::Duration;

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

fn sel(s: Selector) -> u8 {
    u8::from(s)
}

fn phase(p: Phase) -> u8 {
    u8::from(p)
}

fn refused(r: Refused) -> u8 {
    u8::from(r)
}

/// tools/scenarios/`name`.yaml.
fn scenario(name: &str) -> Scenario {
    let path = format!(
        "{}/../tools/scenarios/{name}.yaml",
        env!("CARGO_MANIFEST_DIR")
    );
    Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn drive(driver: impl Drive, until: Duration) -> Trace {
    run_script(
        Variant::ForceAided,
        paper_calibration(Variant::ForceAided),
        driver,
        until,
        ms(5),
    )
    .expect("in-process bus")
}

/// A scenario file up to its final frame (the foot lifted at its `duration`).
fn run_file(sc: Scenario) -> Trace {
    let end = sc.end();
    drive(sc, end)
}

fn run(steps: Vec<(Duration, u8, f64, f64)>, secs: u64) -> Trace {
    let paddles = Vec::new();
    drive(DriverScript { steps, paddles }, Duration::from_secs(secs))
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
        .filter(|x| x.phase != phase(Phase::Torque))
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

/// What a launch to 100 km/h measured (the README's drive table).
struct Launch {
    t100: f64,
    gears: Vec<u8>,
    lo: f64,
    hi: f64,
    tie: f64,
}

/// The launch of `file` (P, D at 0.5 s, a throttle held from 1 s), driven on to 80 s.
fn check_launch(file: &str, last_gear: u8) -> Launch {
    let sc = scenario(file);
    let throttle = sc.inputs_at(sc.duration_s).throttle;
    let tr = run_file(sc.with_duration(80.0));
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
    Launch {
        t100,
        gears: g,
        lo,
        hi,
        tie,
    }
}

#[test]
fn launch_to_100_kmh_at_25_percent_shifts_through_every_gear_in_order() {
    check_launch("paper_upshift", 5);
}

#[test]
fn launch_to_100_kmh_at_full_throttle_shifts_through_every_gear_in_order() {
    check_launch("full_throttle_launch", 3);
}

/// What braking to a stop measured.
struct Braking {
    gears: Vec<u8>,
    open_kmh: f64,
    lo: f64,
    idle_rpm: f64,
}

#[test]
fn braking_to_a_stop_downshifts_to_first_and_opens_before_the_engine_stalls() {
    check_braking();
}

fn check_braking() -> Braking {
    // 40 % up to 5th or 6th, lift off (a lift-foot upshift may follow), then brake at
    // 30 % to a stop.
    let (p, d) = (sel(Selector::P), sel(Selector::D));
    let tr = run(
        vec![
            (ms(0), p, 0.0, 0.0),
            (ms(500), d, 0.0, 0.0),
            (ms(1000), d, 40.0, 0.0),
            (ms(30000), d, 0.0, 0.0),
            (ms(33000), d, 0.0, 30.0),
        ],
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
    Braking {
        gears: g,
        open_kmh: kmh(opened),
        lo,
        idle_rpm: end.engine_rpm,
    }
}

/// Phases of the shift that starts first at or after `t`, in order, and its span.
fn phases_from(tr: &Trace, t: f64) -> (Vec<u8>, f64, f64) {
    let s = after(tr, t);
    let idle = phase(Phase::Idle);
    let i0 = s.iter().position(|x| x.phase != idle).expect("a shift");
    let len = s[i0..]
        .iter()
        .position(|x| x.phase == idle)
        .expect("the shift ends");
    let mut p: Vec<u8> = Vec::new();
    for x in &s[i0..i0 + len] {
        if p.last() != Some(&x.phase) {
            p.push(x.phase);
        }
    }
    (p, s[i0].t, s[i0 + len].t)
}

/// What the kick-down measured.
struct KickDown {
    from: u8,
    start_s: f64,
    duration_s: f64,
    hi: f64,
}

#[test]
fn kick_down_is_a_power_on_downshift_with_the_inertia_phase_first() {
    check_kick_down();
}

fn check_kick_down() -> KickDown {
    let (p, d) = (sel(Selector::P), sel(Selector::D));
    let tr = run(
        vec![
            (ms(0), p, 0.0, 0.0),
            (ms(500), d, 0.0, 0.0),
            (ms(1000), d, 20.0, 0.0),
            (ms(20000), d, 100.0, 0.0),
        ],
        23,
    );
    let before = after(&tr, 19.99)[0].gear_actual;
    assert!(before >= 3, "gear {before} before the kick-down");
    let (p, t0, t1) = phases_from(&tr, 20.0);
    let s = after(&tr, t1)[0];
    assert_eq!(s.gear_actual, before - 1, "kick-down target");
    let order = [Phase::Fill, Phase::Inertia, Phase::Torque, Phase::End].map(phase);
    assert_eq!(p, order, "phase order");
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
    KickDown {
        from: before,
        start_s: t0 - 20.0,
        duration_s: t1 - t0,
        hi,
    }
}

/// Refusal shown within 20 ms (two TCU cycles) of a request at `t`.
fn refusal_after(tr: &Trace, t: f64) -> u8 {
    after(tr, t + 0.02)[0].refused
}

/// What manual mode measured: the time to each honoured Up, the refused Down.
struct Manual {
    up_s: Vec<(u8, f64)>,
    down_kmh: f64,
    down_rpm: f64,
}

#[test]
fn manual_requests_are_honoured_within_a_shift_time_or_refused_with_a_reason() {
    check_manual();
}

fn check_manual() -> Manual {
    // M at 60 %: Up at 1.2 s (standstill: 2nd would lug), 4.0 s (to 2nd), 4.3 s (while
    // that shift runs), 7.0 s (to 3rd), Down at 12 s (fast in 3rd: 2nd would over-rev),
    // D at 16 s, Up at 16.5 s (in D).
    let tr = run_file(scenario("manual_refusals"));
    assert_eq!(refusal_after(&tr, 1.2), refused(Refused::Lug));
    // One shift time: the calibrated phases (0.1 + 0.2 + 0.7 + 0.3 s) plus the
    // synchroniser's preselection (0.2 s) when the gear is not yet on the idle shaft.
    let shift_time = 1.5;
    let mut up_s = Vec::new();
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
        assert_eq!(refusal_after(&tr, t), refused(Refused::None), "Up at {t} s");
        println!("Up at {t} s: gear {to} after {done:.2} s");
        up_s.push((to, done));
    }
    assert_eq!(refusal_after(&tr, 4.3), refused(Refused::ShiftInProgress));
    let s12 = after(&tr, 12.0)[0];
    assert_eq!(s12.gear_actual, 3);
    assert_eq!(
        refusal_after(&tr, 12.0),
        refused(Refused::OverRev),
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
    assert_eq!(refusal_after(&tr, 16.5), refused(Refused::NotInManual));
    println!(
        "Down refused in 3rd at {:.0} km/h, {:.0} rpm",
        kmh(&s12),
        s12.engine_rpm
    );
    Manual {
        up_s,
        down_kmh: kmh(&s12),
        down_rpm: s12.engine_rpm,
    }
}

#[test]
fn manual_down_request_is_honoured_with_the_gear_below_not_preselected() {
    // M at 40 %, Up at 4 s, Down at 6.5 s.
    let tr = run_file(scenario("manual_downshift"));
    assert_eq!(after(&tr, 6.49)[0].gear_actual, 2);
    let done = after(&tr, 6.5)
        .iter()
        .find(|s| s.gear_actual == 1)
        .map(|s| s.t - 6.5)
        .expect("back in 1st");
    assert!(done <= 1.5, "Down honoured after {done:.2} s");
    assert_eq!(refusal_after(&tr, 6.5), refused(Refused::None));
}

#[test]
fn stop_and_go_at_40_percent_braking_keeps_the_engine_above_600_rpm() {
    check_stop_and_go();
}

/// Each cycle's gears and lowest engine speed.
fn check_stop_and_go() -> Vec<(Vec<u8>, f64)> {
    // Three cycles of 30 % for 5 s, then the brake ramped to 40 % to a stop.
    let tr = run_file(scenario("stop_and_go"));
    let mut cycles = Vec::new();
    for start in [1.0, 13.0, 25.0] {
        let s: Vec<Sample> = after(&tr, start + 5.0)
            .iter()
            .take_while(|x| x.t < start + 12.0)
            .copied()
            .collect();
        let (lo, at) = s
            .iter()
            .map(|x| (x.engine_rpm, x.t))
            .fold((f64::MAX, 0.0), |a, b| if b.0 < a.0 { b } else { a });
        println!(
            "stop and go from {start} s: gears {:?}, engine down to {lo:.0} rpm at {at:.2} s",
            gears(&s)
        );
        assert!(lo > 600.0, "engine down to {lo:.0} rpm at {at:.2} s");
        assert_eq!(
            after(&tr, start + 9.8)[0].gear_actual,
            1,
            "cycle from {start} s"
        );
        let cycle: Vec<Sample> = after(&tr, start)
            .iter()
            .take_while(|x| x.t < start + 12.0)
            .copied()
            .collect();
        cycles.push((gears(&cycle), lo));
    }
    cycles
}

/// "1, 2, 3": the gears driven, neutral left out.
fn list(g: &[u8]) -> String {
    let g: Vec<String> = g.iter().filter(|x| **x != 0).map(u8::to_string).collect();
    g.join(", ")
}

fn ordinal(g: u8) -> String {
    match g {
        1 => "1st".into(),
        2 => "2nd".into(),
        3 => "3rd".into(),
        _ => format!("{g}th"),
    }
}

/// The README's table of whole drives, rendered from fresh runs of the checks above.
fn drive_table() -> String {
    let slow = check_launch("paper_upshift", 5);
    let fast = check_launch("full_throttle_launch", 3);
    let b = check_braking();
    let sg = check_stop_and_go();
    let k = check_kick_down();
    let m = check_manual();
    // 2nd and 3rd drive through different final drives
    let car = dct_vehicle::Vehicle::builtin();
    let rpm_in_2nd = m.down_rpm * car.overall_ratio(1) / car.overall_ratio(2);
    let sg_lo = sg.iter().map(|c| c.1).fold(f64::MAX, f64::min);
    let rows = [
        ("launch at 25 % throttle".to_string(), format!(
            "100 km/h after {:.1} s; gears {} in order; engine {:.0}-{:.0} rpm",
            slow.t100, list(&slow.gears), slow.lo, slow.hi
        )),
        ("launch at 100 %".to_string(), format!(
            "100 km/h after {:.1} s; gears {}; engine {:.0}-{:.0} rpm (cut-off {REDLINE_RPM:.0})",
            fast.t100, list(&fast.gears), fast.lo, fast.hi
        )),
        ("both clutches carrying torque outside a torque phase".to_string(), format!(
            "at most {:.1} Nm (the on-coming plates at the kiss point at the end of a fill); the bound is {TIE_UP_NM:.0} Nm",
            slow.tie.max(fast.tie)
        )),
        (format!("braking at 30 % from {} to a stop", ordinal(b.gears[0])), format!(
            "{}; both clutches open at {:.1} km/h, before the car stops; engine never under {:.0} rpm, idling at {:.0} rpm at standstill",
            list(&b.gears), b.open_kmh, b.lo, b.idle_rpm
        )),
        ("stop and go (30 % for 5 s, braking at 40 %)".to_string(), format!(
            "{}; engine never under {sg_lo:.0} rpm (the stall guard opens earlier the faster the engine speed falls)",
            list(&sg[0].0)
        )),
        (format!("kick-down (20 % -> 100 % in {})", ordinal(k.from)), format!(
            "{} -> {} starts {:.2} s after the pedal, Fill, Inertia, Torque, End in {:.2} s, engine up to {:.0} rpm",
            k.from, k.from - 1, k.start_s, k.duration_s, k.hi
        )),
        ("M: Up in 1st, Up in 2nd".to_string(), format!(
            "{} {:.2} s and {} {:.2} s after the request (bound: one shift time, 1.5 s)",
            ordinal(m.up_s[0].0), m.up_s[0].1, ordinal(m.up_s[1].0), m.up_s[1].1
        )),
        ("M: refused requests".to_string(), format!(
            "Up at standstill: Lug; Up during a shift: ShiftInProgress; Down in 3rd at {:.0} km/h ({:.0} rpm; 2nd would turn {:.0}): OverRev; Up in D: NotInManual (each in TCU_ShiftRefused within 20 ms)",
            m.down_kmh, m.down_rpm, (rpm_in_2nd / 100.0).round() * 100.0
        )),
    ];
    let mut t = String::from("| drive | measured |\n|---|---|\n");
    for (what, measured) in rows {
        t += &format!("| {what} | {measured} |\n");
    }
    t
}

const TABLE_BEGIN: &str =
    "<!-- drive table: generated by sim/tests/drive.rs (readme_drive_table_is_a_fresh_run) -->\n";
const TABLE_END: &str = "<!-- end of drive table -->";

/// Every figure of the README's drive table comes from a fresh run, to the digits it
/// prints (the tolerance the README states: half the last digit; the closed loop is
/// deterministic). `DCT_UPDATE_README=1` writes the fresh table into the README.
#[test]
fn readme_drive_table_is_a_fresh_run() {
    dct_sim::readme::check_generated_block(
        concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md"),
        TABLE_BEGIN,
        TABLE_END,
        &drive_table(),
        "DCT_UPDATE_README=1 cargo test --release -p dct-sim --test drive readme",
    );
}
