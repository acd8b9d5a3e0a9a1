//! The selector moved by mistake at speed (issue 11): R or N at 40, 70 and 100 km/h,
//! back to D half a second later, on the paper models in closed loop (TCU core, paper
//! plant with its force-aided actuators). Judged from the plant's physics:
//! - the gear the TCU engages turns the engine inside its band once the clutch is in;
//! - the engine never runs past its limit;
//! - the car's jerk stays within the comfort bound, and each actuator's electrical
//!   power under the 50 W its motor is sized for.
//!
//! The mistake is made once the drive has settled (no shift running, its own jerk
//! under half the bound for half a second) at or past the speed, so the jerk that
//! follows is the TCU's doing, not the launch's or an upshift's.
use dct_actuator::Variant;
use dct_dbc::DrvInputsDrvSelector as Selector;
use dct_sim::paper::{paper_calibration, run_script, Sample, Trace};
use dct_sim::DriverScript;
use std::time::Duration;

/// The engine's limit [rpm]: its 7000 rpm fuel cut-off, which it overshoots by itself
/// by a few rpm (7003.5 measured in N at full throttle), so 7050; only the wheels
/// could drive it further, through a clutch closed on too low a gear.
const ENGINE_LIMIT_RPM: f64 = 7050.0;
/// Where the engine must turn once the gear is in [rpm]: between the lowest speed it
/// pulls well (the calibration's `min_rpm_after_upshift`) and its 7000 rpm cut-off.
/// (The gear is chosen for at most 6000 rpm, the calibration's
/// `max_rpm_after_downshift`; on full throttle the car gains speed until the clutch
/// is in: 6342 rpm measured in 2nd at 70 km/h, short of the 2 -> 3 line.)
const BAND_RPM: (f64, f64) = (1100.0, 7000.0);
/// The comfort bound on the jerk [m/s^3] after the 10 Hz filter, the one the shifts
/// are held to (the paper's upshift: 6.3).
const JERK_BOUND: f64 = 10.0;
/// The actuator motor's rating [W]: the paper's "a 50 W motor suffices".
const MOTOR_W: f64 = 50.0;

fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

fn sel(s: Selector) -> u8 {
    u8::from(s)
}

fn drive(steps: Vec<(Duration, u8, f64, f64)>, until: Duration) -> Trace {
    let script = DriverScript {
        steps,
        paddles: Vec::new(),
    };
    let cal = paper_calibration(Variant::ForceAided);
    run_script(Variant::ForceAided, cal, script, until, ms(1)).expect("in-process bus")
}

/// P, D at 0.5 s, `throttle` % (`lift`: the foot off once at `kmh`): when the car
/// reaches `kmh` and the first instant after it at which the drive has settled (its
/// peak jerk over the half second before under half the bound), both [ms], so what
/// follows is the mistake's doing.
fn settled_at(kmh: f64, throttle: f64, lift: bool) -> (u64, u64) {
    let d = sel(Selector::D);
    let mut steps = vec![
        (ms(0), sel(Selector::P), 0.0, 0.0),
        (ms(500), d, 0.0, 0.0),
        (ms(1000), d, throttle, 0.0),
    ];
    let tr = drive(steps.clone(), Duration::from_secs(40));
    let s = tr.samples.iter().find(|s| s.vehicle_mps * 3.6 >= kmh);
    let reach = s
        .unwrap_or_else(|| panic!("{kmh} km/h not reached at {throttle} %"))
        .t;
    let reach_ms = (reach * 1000.0) as u64;
    let tr = if lift {
        // Coasting: the foot comes off at the speed.
        steps.push((ms(reach_ms), d, 0.0, 0.0));
        drive(steps, Duration::from_secs(60))
    } else {
        tr
    };
    let j = tr.jerk();
    let mut since = reach;
    for (k, s) in tr.samples.iter().enumerate().filter(|(_, s)| s.t >= reach) {
        if j[k].abs() >= JERK_BOUND / 2.0 || s.phase != 0 {
            since = s.t;
        } else if s.t - since >= 0.5 {
            return (reach_ms, (s.t * 1000.0).round() as u64);
        }
    }
    panic!("{kmh} km/h at {throttle} %: the drive never settles")
}

/// What one mistake did to the car.
struct Outcome {
    /// Road speed when the mistake was made [km/h].
    kmh: f64,
    gear: u8,
    /// Engine speed when the engagement was over [rpm].
    rpm_in_gear: f64,
    /// How long from D until the gear was in [s].
    engaged_after_s: f64,
    max_rpm: f64,
    peak_jerk: f64,
    /// The drive's own peak jerk in the half second before the mistake [m/s^3].
    jerk_before: f64,
    /// When the peak jerk came, from the mistake [s].
    jerk_at_s: f64,
    peak_w: [f64; 2],
    /// When the larger of the two peaks came, from the mistake [s].
    power_at_s: f64,
}

/// At `kmh` with `throttle` % (`lift`: coasting, the foot off), the selector to
/// `mistake`, and back to D `back_ms` later.
fn mistake(kmh: f64, throttle: f64, lift: bool, mistake: Selector, back_ms: u64) -> Outcome {
    let (reach, t) = settled_at(kmh, throttle, lift);
    let d = sel(Selector::D);
    let mut steps = vec![
        (ms(0), sel(Selector::P), 0.0, 0.0),
        (ms(500), d, 0.0, 0.0),
        (ms(1000), d, throttle, 0.0),
    ];
    let foot = if lift {
        // As in `settled_at`: the foot off at the speed, the mistake once settled.
        steps.push((ms(reach), d, 0.0, 0.0));
        0.0
    } else {
        throttle
    };
    steps.push((ms(t), sel(mistake), foot, 0.0));
    steps.push((ms(t + back_ms), d, foot, 0.0));
    let tr = drive(steps, ms(t + back_ms + 5500));
    let (t0, back) = (t as f64 / 1000.0, (t + back_ms) as f64 / 1000.0);
    // Over once the TCU reports a gear again, with no phase running.
    let done: &Sample = tr
        .samples
        .iter()
        .find(|s| s.t > back && s.gear_actual != 0 && s.phase == 0)
        .unwrap_or_else(|| panic!("{kmh} km/h, {mistake:?}: no gear within 5.5 s of D"));
    // The window: from the mistake to one second after the gear is in, or to the
    // next shift's start if that comes first (a shift is judged by its own tests).
    let next_shift = tr
        .samples
        .iter()
        .find(|s| s.t > done.t && s.phase != 0)
        .map_or(f64::MAX, |s| s.t);
    let end = (done.t + 1.0).min(next_shift);
    let w = &tr.samples[tr.window(t0, end)];
    let j = tr.jerk();
    let peak_jerk = |from, to| {
        j[tr.window(from, to)]
            .iter()
            .fold(0.0f64, |m, x| m.max(x.abs()))
    };
    Outcome {
        kmh: w.first().map_or(0.0, |s| s.vehicle_mps * 3.6),
        gear: done.gear_actual,
        rpm_in_gear: done.engine_rpm,
        engaged_after_s: done.t - back,
        max_rpm: w.iter().map(|s| s.engine_rpm).fold(0.0, f64::max),
        peak_jerk: peak_jerk(t0, end),
        jerk_before: peak_jerk(t0 - 0.5, t0),
        jerk_at_s: {
            let r = tr.window(t0, end);
            let k = r
                .clone()
                .max_by(|a, b| j[*a].abs().total_cmp(&j[*b].abs()))
                .unwrap_or(r.start);
            tr.samples[k].t - t0
        },
        peak_w: [0, 1].map(|k| tr.peak_electrical_w(k, t0, end)),
        power_at_s: w
            .iter()
            .max_by(|a, b| {
                let p = |s: &Sample| s.electrical_w[0].max(s.electrical_w[1]);
                p(a).total_cmp(&p(b))
            })
            .map_or(0.0, |s| s.t - t0),
    }
}

fn check(kmh: f64, throttle: f64, lift: bool, m: Selector) {
    check_held(kmh, throttle, lift, m, 500);
}

/// As [`check`], back to D `back_ms` after the mistake.
fn check_held(kmh: f64, throttle: f64, lift: bool, m: Selector, back_ms: u64) {
    let o = mistake(kmh, throttle, lift, m, back_ms);
    let how = if lift { " coasting" } else { "" };
    let what = format!(
        "{kmh} km/h ({:.1}) at {throttle} %{how}, {m:?} then D after {back_ms} ms: gear {} in {:.2} s at {:.0} rpm, engine up to {:.0} rpm, jerk {:.1} m/s^3 at +{:.2} s ({:.1} before), motor power {:.1?} W at +{:.2} s",
        o.kmh, o.gear, o.engaged_after_s, o.rpm_in_gear, o.max_rpm, o.peak_jerk, o.jerk_at_s, o.jerk_before, o.peak_w, o.power_at_s
    );
    println!("{what}");
    assert!(
        (BAND_RPM.0..=BAND_RPM.1).contains(&o.rpm_in_gear),
        "engine outside its band in gear: {what}"
    );
    assert!(o.max_rpm <= ENGINE_LIMIT_RPM, "over-rev: {what}");
    // Settled near the speed asked for: an upshift may come first, and coasting
    // slows the car down.
    assert!((kmh - 10.0..kmh + 15.0).contains(&o.kmh), "speed: {what}");
    assert!(o.peak_jerk <= JERK_BOUND, "jerk: {what}");
    assert!(o.peak_w.iter().all(|w| *w < MOTOR_W), "motor power: {what}");
}

/// The speeds and the throttle on the way there: at 40 km/h full throttle still
/// shakes from the launch and the 1 -> 2 upshift (its own jerk over 10 m/s^3 until 70
/// km/h), so half throttle there.
const ON_THROTTLE: [(f64, f64); 3] = [(40.0, 50.0), (70.0, 100.0), (100.0, 100.0)];

#[test]
fn reverse_by_mistake_at_40_70_and_100_kmh_on_the_throttle() {
    for (kmh, throttle) in ON_THROTTLE {
        check(kmh, throttle, false, Selector::R);
    }
}

#[test]
fn neutral_by_mistake_at_40_70_and_100_kmh_on_the_throttle() {
    for (kmh, throttle) in ON_THROTTLE {
        check(kmh, throttle, false, Selector::N);
    }
}

#[test]
fn neutral_by_mistake_while_coasting_at_40_70_and_100_kmh() {
    // Coasting: the engine idles in N; D pulls it up to the gear's speed.
    for kmh in [40.0, 70.0, 100.0] {
        check(kmh, 100.0, true, Selector::N);
    }
}

#[test]
fn reverse_by_mistake_at_70_kmh_on_half_throttle() {
    check(70.0, 50.0, false, Selector::R);
}

#[test]
fn neutral_held_for_3_s_at_70_kmh_on_full_throttle() {
    // The clutch is fully open and the engine at its cut-off when D comes: the whole
    // engagement, fill and slip from 7000 rpm.
    check_held(70.0, 100.0, false, Selector::N, 3000);
}
