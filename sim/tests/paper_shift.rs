//! The paper's 1 -> 2 upshift at 25 % throttle in closed loop with the paper plant (TCU core + two force-aided lever actuators + the
//! 4-DOF driveline, stepped together in virtual time; `dct_sim::paper`), with the
//! paper calibration (`dct_sim::paper::paper_calibration`).
use dct_actuator::Variant;
use dct_sim::paper::{run_both, summarise, Summary, Trace};
use std::sync::OnceLock;

fn runs() -> &'static (Trace, Trace, Summary) {
    static RUNS: OnceLock<(Trace, Trace, Summary)> = OnceLock::new();
    RUNS.get_or_init(|| {
        let (with, without) = run_both().expect("closed loop");
        let sum = summarise(&with, &without).expect("the 1 -> 2 shift completes");
        eprintln!("{sum}");
        (with, without, sum)
    })
}

fn within(x: f64, target: f64, rel: f64) -> bool {
    (x - target).abs() <= rel * target
}

/// Fill 0.1 s, torque phase 0.2 s, inertia phase 0.6 s, each within 20 %, and the
/// shift (fill + torque + inertia, as the paper counts its 0.9 s) within 10 %; for the
/// actuators with and without the spring. Durations are the TCU's own phase changes,
/// sampled every millisecond (the TCU steps every 10 ms).
#[test]
fn phase_durations_match_the_paper() {
    let (_, _, s) = runs();
    for (name, t) in [
        ("with spring", s.times),
        ("without spring", s.times_no_spring),
    ] {
        let msg = format!("{name}: {t:?}");
        assert!(within(t.fill_s(), 0.1, 0.2), "fill {}: {msg}", t.fill_s());
        assert!(
            within(t.torque_s(), 0.2, 0.2),
            "torque {}: {msg}",
            t.torque_s()
        );
        assert!(
            within(t.inertia_s(), 0.6, 0.2),
            "inertia {}: {msg}",
            t.inertia_s()
        );
        assert!(
            within(t.shift_s(), 0.9, 0.1),
            "shift {}: {msg}",
            t.shift_s()
        );
    }
}

/// The same phases measured from the driveline instead of the TCU's state (the TCU's
/// torque phase ends on a 200 ms timer, so its own duration cannot fail): the torque
/// phase from the first on-coming clutch torque to the off-going clutch's zero torque,
/// the inertia phase from the on-coming slip's reversal to synchronisation
/// (`Trace::physical_phases`). Each within 20 % of the paper's 0.2 and 0.6 s, in this
/// order in time, with the slip's reversal no earlier than the off-going clutch's
/// release (the engine cannot be pulled down while the off-going clutch holds it) and
/// no more than 20 ms after it.
#[test]
fn phases_measured_from_the_physics_match_the_paper() {
    let (_, _, s) = runs();
    for (name, p, t) in [
        ("with spring", s.physics, s.times),
        ("without spring", s.physics_no_spring, s.times_no_spring),
    ] {
        let msg = format!("{name}: {p:?}, TCU {t:?}");
        assert!(within(p.torque_s(), 0.2, 0.2), "torque phase: {msg}");
        assert!(within(p.inertia_s(), 0.6, 0.2), "inertia phase: {msg}");
        assert!(t.fill <= p.torque_start, "{msg}");
        assert!(p.torque_start < p.torque_end, "{msg}");
        let lag = p.inertia_start - p.torque_end;
        assert!(
            (0.0..=0.02).contains(&lag),
            "slip reversal {lag} s after the release: {msg}"
        );
        assert!(p.sync < t.done, "{msg}");
    }
}

/// The fill drives the on-coming motor through the clearance at the current limit and
/// brakes it (negative current) before the kiss point; the plates then touch softly.
///
/// The TCU can change the fill's target only every 10 ms, when the motor moves
/// ~1.5 rad per cycle, so the landing is not exact: the motor ends at most 0.5 rad
/// past the kiss point and the touch force stays below 300 N (23 Nm of clutch torque,
/// half the engine's torque at this throttle), where aiming beyond the kiss point for
/// one more cycle would press the plates with ~870 N.
#[test]
fn fill_runs_at_full_current_and_brakes_before_the_kiss_point() {
    let (with, _, s) = runs();
    let t = s.times;
    let kiss = dct_sim::paper::paper_calibration(Variant::ForceAided).kiss_angle_rad;
    let fill: Vec<_> = with
        .samples
        .iter()
        .filter(|x| x.t >= t.fill && x.t < t.torque)
        .collect();
    let i_max = fill.iter().map(|x| x.current_a[1]).fold(0.0, f64::max);
    assert!(
        i_max > 7.5,
        "fill current peaks at {i_max} A, not at the 8 A limit"
    );
    let brake = fill
        .iter()
        .find(|x| x.current_a[1] < -7.0)
        .expect("the fill never brakes");
    assert!(
        brake.angle_rad[1] < kiss,
        "braking starts at {} rad, past the kiss point {kiss}",
        brake.angle_rad[1]
    );
    let around: Vec<_> = with
        .samples
        .iter()
        .filter(|x| x.t >= t.fill && x.t < t.torque + 0.03)
        .collect();
    let over = around.iter().map(|x| x.angle_rad[1]).fold(0.0, f64::max) - kiss;
    let touch = around
        .iter()
        .map(|x| x.normal_force_n[1])
        .fold(0.0, f64::max);
    assert!(over < 0.5, "the motor ends {over} rad past the kiss point");
    assert!(touch < 300.0, "the plates touch with {touch} N");
}

/// No torque spike: the vehicle's jerk stays within 10 m/s^3 from the start of the
/// fill to 0.5 s after the shift.
///
/// Jerk is the derivative of the vehicle's longitudinal acceleration (from the 4-DOF
/// driveline's vehicle speed, which the half-shaft torque drives), low-pass filtered at
/// 10 Hz (2nd-order Butterworth) first: occupants feel longitudinal motion up to a few
/// hertz (ISO 2631-1 weights x-axis acceleration flat to 2 Hz and falling above), and
/// an unfiltered derivative would count the half-shaft's numerical ripple. 10 m/s^3 is
/// the shift-comfort limit most often cited in DCT shift-quality work (the German
/// recommendation; the Chinese one is 17.64 m/s^3), i.e. the stricter of the two.
#[test]
fn output_torque_has_no_spike_jerk_below_10_m_s3() {
    let (with, _, s) = runs();
    let j = with.peak_jerk(s.times.fill, s.times.done + 0.5);
    assert!(j <= 10.0, "peak jerk {j} m/s^3");
    assert_eq!(s.peak_jerk, j);
}

/// A 50 W motor suffices: the on-coming motor's electrical input power u i (bridge
/// voltage x armature current, `ActuatorWithController::electrical_power_w`, positive
/// when drawn from the supply) peaks at no more than 50 W over the shift, and its
/// mechanical output (torque x speed) stays below that. Note that 12 V x 8 A = 96 W is
/// not what the motor draws: at the 8 A limit the bridge voltage is R i + Ke w, which
/// reaches 12 V only near 390 rad/s; the fill's bang-bang travel over 8.3 rad peaks
/// near 180 rad/s (~45 W).
#[test]
fn a_50_w_motor_suffices() {
    let (_, _, s) = runs();
    assert!(
        s.peak_electrical_w <= 50.0,
        "peak u i {} W",
        s.peak_electrical_w
    );
    assert!(
        s.peak_mechanical_w < s.peak_electrical_w,
        "mechanical {} W",
        s.peak_mechanical_w
    );
}

/// The spring lowers the on-coming motor's power by the paper's ~30 %, within 5
/// points: mean |u i| over the shift (fill start to the end of the End phase), with
/// vs without the spring, the normal force following the same TCU profile in both.
/// The fill (clearance travel at the current limit, where the spring's moment is
/// still near zero) costs the same in both and dilutes the saving; after the fill
/// it is about 50 % (copper losses go with the square of the holding current).
#[test]
fn the_spring_lowers_the_on_coming_motor_power_by_30_percent() {
    let (_, _, s) = runs();
    let saving = 100.0 * s.power_saving();
    assert!(
        (25.0..=35.0).contains(&saving),
        "saving {saving:.1} %, paper ~30 %: {s}"
    );
}

/// The README's paragraph on the paper shift states these figures at the precision it
/// prints them; a fresh run must print the same, so README and code cannot drift.
#[test]
fn the_readme_states_the_figures_of_a_fresh_run() {
    let (_, _, s) = runs();
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md"))
        .expect("README.md");
    let t = &s.times;
    let expected = [
        format!(
            "fill {:.3} s, torque phase {:.3} s",
            t.fill_s(),
            t.torque_s()
        ),
        format!("inertia phase {:.3} s", t.inertia_s()),
        format!(
            "torque phase {:.3} s and inertia phase {:.3} s",
            s.physics.torque_s(),
            s.physics.inertia_s()
        ),
        format!(
            "without the spring {:.3} and {:.3} s",
            s.physics_no_spring.torque_s(),
            s.physics_no_spring.inertia_s()
        ),
        format!(
            "the plates touch {:.0} ms later",
            1e3 * (s.physics_no_spring.torque_start - s.physics.torque_start)
        ),
        format!(
            "{:.0} ms before the plates lock",
            1e3 * (s.physics.sync - t.end)
        ),
        format!("peak jerk {:.2} m/s^3", s.peak_jerk),
        format!(
            "peak electrical power of the on-coming motor {:.1} W",
            s.peak_electrical_w
        ),
        format!(
            "{:.2} W with the spring and {:.2} W without: {:.1} %",
            s.mean_power_w,
            s.mean_power_no_spring_w,
            100.0 * s.power_saving()
        ),
    ];
    // The README wraps lines; compare with line breaks as spaces.
    let flat = readme.replace('\n', " ");
    for e in expected {
        let e = e.replace('\n', " ");
        assert!(flat.contains(&e), "README.md does not say {e:?}");
    }
}
