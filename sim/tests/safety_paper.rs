//! Safety invariants over random driver timelines on the paper models (issue 11): the
//! TCU core with the force-aided calibration against the paper plant (two force-aided
//! actuators, the 4-DOF driveline), in closed loop. A timeline is what a careless driver
//! does: selector moves at any speed (R and N at speed, P at speed, rapid toggling),
//! pedal steps, brake, paddles in M. Judged from the plant's physics, never from the
//! TCU's own flags:
//! - **over-rev**: the engine never turns faster than its limit;
//! - **stall**: the engine never falls to its stall speed;
//! - **jerk**: after a selector move, at any speed and pedal, once the drive has
//!   settled, the car's jerk stays within a stated bound.
use dct_actuator::Variant;
use dct_sim::paper::{paper_calibration, run_script, Trace, SAMPLE_S};
use dct_sim::readme;
use dct_sim::DriverScript;
mod paper_drives;
use paper_drives::{script, segment, Segment, D, ENGINE_LIMIT_RPM, M, N, P, STALL_RPM};
use proptest::prelude::*;
use std::time::Duration;

/// Jerk bound after a selector move [m/s^3], after the 10 Hz comfort filter, over the
/// 2.5 s that follow it, when the pedal stays put from half a second before: the TCU's
/// own doing. Stated above the 10 m/s^3 comfort bound of a single shift because a move
/// can land in the middle of a shift (cut short by N) and the drive may still shake
/// from a pedal step before. The defects this guards against measured several hundred
/// (1st engaged at 70 km/h) and up to 148 (D after N or P with the pedal held: the
/// clutch took the revved engine's torque at once, or locked on a falling engine).
const JERK_BOUND: f64 = 30.0;

/// The timeline driven on the paper models: its trace, script and end.
fn run(segments: &[Segment], paddles: &[(u64, u8)]) -> (Trace, DriverScript, Duration) {
    let (s, end) = script(segments, paddles);
    let cal = paper_calibration(Variant::ForceAided);
    let tr = run_script(
        Variant::ForceAided,
        cal,
        s.clone(),
        end,
        Duration::from_millis(1),
    )
    .expect("in-process bus");
    (tr, s, end)
}

/// The timeline driven on the paper models: what went wrong, and how many selector
/// moves were judged for jerk.
fn drive(segments: &[Segment], paddles: &[(u64, u8)]) -> (Vec<String>, usize) {
    let (tr, s, _) = run(segments, paddles);
    violations(&tr, &s)
}

/// The largest |jerk| [m/s^3] of `jerk` (the trace's) from `from` to `to` [s].
fn peak_jerk(tr: &Trace, jerk: &[f64], from: f64, to: f64) -> f64 {
    jerk[tr.window(from, to)]
        .iter()
        .fold(0.0f64, |m, x| m.max(x.abs()))
}

/// What went wrong in a run, judged on its trace, and how many moves were judged.
fn violations(tr: &Trace, s: &DriverScript) -> (Vec<String>, usize) {
    let mut v = Vec::new();
    let mut judged = 0;
    let jerk = tr.jerk();
    let peak_jerk = |from, to| peak_jerk(tr, &jerk, from, to);
    let after_start = tr.samples.iter().filter(|x| x.t >= 0.5);
    for x in after_start {
        if x.engine_rpm > ENGINE_LIMIT_RPM {
            v.push(format!("{:.3} s: engine at {:.0} rpm", x.t, x.engine_rpm));
            break;
        }
        if x.engine_rpm < STALL_RPM {
            v.push(format!(
                "{:.3} s: engine down to {:.0} rpm",
                x.t, x.engine_rpm
            ));
            break;
        }
    }
    for w in s.steps.windows(2) {
        let ((t_prev, sel_prev, thr_prev, brk_prev), (t, sel, thr, brk)) = (w[0], w[1]);
        let pedal_still = thr == thr_prev && brk == brk_prev;
        let since_prev = t.saturating_sub(t_prev);
        if sel == sel_prev || !pedal_still || since_prev < Duration::from_millis(500) {
            continue;
        }
        let t0 = t.as_secs_f64();
        // Judged when the drive has settled (its own jerk under half the bound over
        // the half second before): a tip-out's shuffle rings on for seconds in 1st
        // (100 m/s^3 measured), and what follows a move then is not the move's doing.
        let settled = peak_jerk(t0 - 0.5, t0) < JERK_BOUND / 2.0;
        // A paddle request near the move starts a shift the driver asked for, judged
        // by the shift's own tests.
        let paddle = s
            .paddles
            .iter()
            .any(|(at, _)| (t0 - 1.0..t0 + 2.5).contains(&at.as_secs_f64()));
        if !settled || paddle {
            continue;
        }
        let next = s
            .steps
            .iter()
            .find(|n| n.0 > t)
            .map_or(f64::MAX, |n| n.0.as_secs_f64());
        let end = (t0 + 2.5).min(next);
        let j = peak_jerk(t0, end);
        judged += 1;
        if j > JERK_BOUND {
            v.push(format!(
                "{t0:.3} s: selector {sel_prev} -> {sel}: jerk {j:.1} m/s^3"
            ));
        }
    }
    (v, judged)
}

proptest! {
    // A fixed seed: CI runs the same 1024 timelines every time (PROPTEST_RNG_SEED=N
    // overrides it to try others; PROPTEST_CASES=N runs more).
    #![proptest_config(ProptestConfig {
        cases: 1024,
        rng_seed: proptest::test_runner::RngSeed::Fixed(11),
        ..ProptestConfig::default()
    })]

    #[test]
    fn random_selector_and_pedal_timelines_keep_the_engine_and_the_car_safe(
        segments in prop::collection::vec(segment(), 2..10),
        paddles in prop::collection::vec((500u64..20_000, 1u8..3), 0..6),
    ) {
        let (v, _) = drive(&segments, &paddles);
        prop_assert!(v.is_empty(), "{:?}", &v[..v.len().min(5)]);
    }
}

/// Found by `PROPTEST_RNG_SEED=13`: reverse at full throttle, D refused while the car
/// still rolls back, a 60 % brake to a stop, then 8 % throttle. The engine, still winding
/// down from its cut-off, shook the driveline as the clutch took it; a momentary sync at
/// 2.2 km/h clamped 1st and the engine stalled (295 rpm). 1st now locks only where the
/// road speed keeps the engine above its unlock speed.
#[test]
fn reverse_then_braked_stop_then_a_touch_of_throttle_does_not_stall() {
    for d_ms in [1639, 2139] {
        let segments = [
            (1343, 1, 100.0, 0.0),
            (d_ms, D, 100.0, 0.0),
            (3889, D, 0.0, 59.92672133785639),
            (200, D, 8.175725134694842, 0.0),
        ];
        let (v, _) = drive(&segments, &[]);
        assert!(v.is_empty(), "D for {d_ms} ms: {v:?}");
    }
}

/// A careless launch: the pedal held down in N or P (0.6 s: the engine still rising; 2 s:
/// at or near its 7000 rpm cut-off), then D at a standstill with the pedal kept there.
/// Each move is judged like the random timelines'. Measured before the fix: up to 148
/// m/s^3 (N at 20 % for 2 s), 111 (N at 30 % for 0.6 s), 110 (P at 75 % for 2 s).
#[test]
fn d_after_n_or_p_with_the_pedal_held_launches_within_the_jerk_bound() {
    let mut failures = Vec::new();
    for held in [N, P] {
        for ms in [600, 2000] {
            for thr in [20.0, 30.0, 45.0, 60.0, 75.0, 90.0, 100.0] {
                let (v, judged) = drive(&[(ms, held, thr, 0.0), (4000, D, thr, 0.0)], &[]);
                assert!(
                    judged >= 1,
                    "{held} for {ms} ms at {thr} %: the move to D was not judged"
                );
                failures.extend(
                    v.into_iter()
                        .map(|v| format!("{held} {ms} ms {thr} %: {v}")),
                );
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// Timelines that other proptest seeds found once the speed and pedal exclusions were
/// gone (`PROPTEST_RNG_SEED=1..6`), each with what it measured then:
/// - P at full throttle in 1st at 45 km/h: the car drove the engine into its fuel cut
///   during the release, and the hard guard opened the clutch at once (49 m/s^3);
/// - M at full throttle held to 50 km/h, then P (30.1);
/// - D right after R on full throttle at a standstill, reverse's clutch opened at once
///   (46, and 33 with the forward creep still being let go);
/// - N at full throttle, then D at 10 km/h with the engine at 5500 rpm: the rolling
///   engagement took 39 Nm in one cycle (45);
/// - D after P while coasting at 13 km/h: the engagement's clamp began with the clutch
///   open for a cycle (32);
/// - reverse at 35 km/h on full throttle, then D: the slipping clutch locked as it was
///   let go (30.7);
/// - a kick-down 3 -> 2 at 31 km/h whose pedal came off as the shift began
///   (`PROPTEST_RNG_SEED=4`, M selected during it): the power-on inertia phase waited
///   0.8 s in neutral for an engine that could not rise, then the end phase clamped on
///   900 rpm of slip (63.9);
/// - M, then D while coasting down 2 -> 1 at 12 km/h (`PROPTEST_RNG_SEED=1`): the
///   on-coming clutch's shaft swung with the half shafts, a peak of it passed for sync,
///   and the end phase clamped on 300 rpm of slip (30.6);
/// - P at full throttle right after a launch, then D at 4.5 km/h with the clutch still
///   being let go (`PROPTEST_RNG_SEED=8`): the launch took up the command of the
///   launch before P and stepped from 47 to 87 Nm (32.9);
/// - the engine revved to its cut-off in P, M with the foot off, then D
///   (`PROPTEST_RNG_SEED=21 PROPTEST_CASES=1024`): the revved launch held 114 Nm as the
///   input shaft, rising with the car, met the engine still falling 6500 rpm/s, and the
///   plates locked (75.1);
/// - reverse at full throttle to the cut-off, then D (`PROPTEST_RNG_SEED=21
///   PROPTEST_CASES=1024`): the fuel cut's torque step swung the half shafts, they drove
///   the engine past the hard guard, and the guard opened the clutch in one step (54.5;
///   see `reverse_at_full_throttle_settles_under_the_cut_off`);
/// - N at full throttle, then D with the foot off, M during the launch
///   (`PROPTEST_RNG_SEED=23 PROPTEST_CASES=1024`): the launch, its torque bounded to fall
///   to its locked value within half the slip, still locked with 40 Nm on the plates
///   (31.2); and P at full throttle, D, M with the foot off, then D (`PROPTEST_RNG_SEED=25`,
///   52.7). The bound is a third of the slip now;
/// - coast upshifts 1 -> 2 at 5100-5700 rpm, M with the foot off, then D
///   (`PROPTEST_RNG_SEED=16` and `4`, 1024 timelines): released by position, the
///   off-going clutch dropped the engine's drag in its last 30-40 ms (32.0), and once it let
///   the drag fade instead, the on-coming plates, left at no force in the clearance,
///   closed with a jump when the inertia phase first asked them for torque (30.1);
/// - [`FLOORED_DURING_AN_ENGAGEMENT`] (`PROPTEST_RNG_SEED=29`, 36.5);
/// - [`FOOT_LIFTED_IN_A_REVVED_LAUNCH`] (`PROPTEST_RNG_SEED=30`, 31.2), and P at full
///   throttle for 0.46 s, D at 68 % for 0.59 s, M with the foot off, then D
///   (`PROPTEST_RNG_SEED=13`, 30.2): the same lock.
#[test]
fn timelines_found_by_other_seeds_stay_within_the_invariants() {
    let found: [&[Segment]; 19] = [
        FLOORED_DURING_AN_ENGAGEMENT,
        FOOT_LIFTED_IN_A_REVVED_LAUNCH,
        &[
            (461, P, 100.0, 0.0),
            (590, D, 68.29068065554434, 0.0),
            (500, M, 0.0, 0.0),
            (200, D, 0.0, 0.0),
        ],
        &[(2550, D, 100.0, 0.0), (200, P, 100.0, 0.0)],
        &[(2881, M, 100.0, 0.0), (200, P, 100.0, 0.0)],
        &[
            (417, D, 100.0, 0.0),
            (500, 1, 100.0, 0.0),
            (200, D, 100.0, 0.0),
        ],
        &[
            (301, D, 0.0, 0.0),
            (670, 1, 100.0, 0.0),
            (200, D, 100.0, 0.0),
        ],
        &[
            (200, D, 100.0, 0.0),
            (874, D, 100.0, 0.0),
            (1362, N, 100.0, 0.0),
            (200, D, 100.0, 0.0),
        ],
        &[
            (1081, D, 100.0, 0.0),
            (550, D, 100.0, 0.0),
            (1182, D, 0.0, 0.0),
            (1668, P, 0.0, 0.0),
            (200, D, 0.0, 0.0),
        ],
        &[
            (211, D, 100.0, 0.0),
            (2320, 1, 100.0, 0.0),
            (200, D, 100.0, 0.0),
        ],
        &[
            (2221, D, 61.97163829940419, 0.0),
            (2300, D, 0.0, 0.0),
            (340, D, 59.513049923993194, 0.0),
            (641, D, 0.0, 0.0),
            (200, M, 0.0, 0.0),
        ],
        &[
            (901, D, 67.08788118126462, 0.0),
            (700, D, 13.09474291565715, 0.0),
            (200, D, 0.0, 0.0),
            (1330, M, 0.0, 0.0),
            (293, D, 0.0, 0.0),
        ],
        &[
            (681, D, 100.0, 0.0),
            (517, P, 100.0, 0.0),
            (200, D, 100.0, 0.0),
        ],
        &[
            (1000, P, 100.0, 0.0),
            (500, M, 0.0, 0.0),
            (200, D, 0.0, 0.0),
        ],
        &[
            (1000, N, 0.0, 0.0),
            (2326, P, 0.0, 0.0),
            (3972, D, 0.0, 0.0),
            (3729, 1, 100.0, 0.0),
            (200, D, 100.0, 0.0),
        ],
        &[
            (3385, N, 100.0, 0.0),
            (879, D, 0.0, 0.0),
            (200, M, 0.0, 0.0),
        ],
        &[
            (541, P, 100.0, 0.0),
            (200, D, 100.0, 0.0),
            (500, M, 0.0, 0.0),
            (200, D, 0.0, 0.0),
        ],
        &[
            (3614, D, 0.0, 0.0),
            (355, D, 100.0, 0.0),
            (3373, D, 100.0, 49.432236237374575),
            (419, D, 100.0, 0.0),
            (1000, M, 0.0, 0.0),
            (200, D, 0.0, 0.0),
        ],
        &[
            (1562, N, 100.0, 0.0),
            (2469, D, 100.0, 0.0),
            (880, M, 0.0, 0.0),
            (200, D, 0.0, 0.0),
        ],
    ];
    for segments in found {
        let (v, _) = drive(segments, &[]);
        assert!(v.is_empty(), "{segments:?}: {v:?}");
    }
}

/// A full-throttle launch, the foot off, P at full throttle at 57 km/h (the engine revs
/// to its cut-off), D with the foot off (a rolling engagement of 4th), the pedal floored
/// 0.9 s later while 4th's clutch slips, then M and D (found by `PROPTEST_RNG_SEED=29`).
const FLOORED_DURING_AN_ENGAGEMENT: &[Segment] = &[
    (2974, D, 100.0, 0.0),
    (1559, D, 0.0, 0.0),
    (656, D, 0.0, 0.0),
    (2455, P, 100.0, 0.0),
    (897, D, 0.0, 0.0),
    (2659, D, 100.0, 0.0),
    (3269, M, 100.0, 0.0),
    (200, D, 100.0, 0.0),
];

/// The pedal floored during a rolling engagement: the engine may drive the slipping
/// clutch with no more than the clutch carries at its holding force (234 Nm) less what
/// pulls it down to the shaft. It drove it with up to 244 Nm: 4th's clutch slipped 2500
/// rpm at its full 234 Nm for 3.5 s, the engagement's plan ran late and started again
/// from the touch force, dropping 234 Nm in 0.12 s (36.5 m/s^3), and the even clutch took
/// 404.6 kJ in 7.9 s of slip from the move to D on. Judged from the plant: the energy the
/// clutches turn into heat, torque times slip speed, and the jerk invariants.
#[test]
fn the_pedal_floored_during_a_rolling_engagement_pulls_the_engine_down_without_burning_the_clutch()
{
    let (tr, s, end) = run(FLOORED_DURING_AN_ENGAGEMENT, &[]);
    let (v, _) = violations(&tr, &s);
    assert!(v.is_empty(), "{v:?}");
    // From the move to D with the foot off (8.144 s: the script starts with 0.5 s in P)
    // to the end.
    let heat_kj = |k: usize| {
        tr.samples
            .iter()
            .filter(|x| x.t >= 8.144)
            .map(|x| (x.clutch_torque_nm[k] * (x.engine_rpm - x.input_rpm[k])).abs())
            .sum::<f64>()
            * std::f64::consts::PI
            / 30.0
            * SAMPLE_S
            * 1e-3
    };
    let (odd, even) = (heat_kj(0), heat_kj(1));
    let jerk = peak_jerk(&tr, &tr.jerk(), 8.144, end.as_secs_f64());
    println!("from the move to D: slip energy odd clutch {odd:.1} kJ, even clutch {even:.1} kJ; jerk {jerk:.2} m/s^3");
    // 75.5 kJ measured (the engine pulled from 7000 rpm to 4th's 2200 along the plan,
    // then the kick-down to 3rd), against 404.6 before.
    assert!(even < 100.0, "{even:.1} kJ");
    readme::assert_figure("the engine comes down along the plan, ", jerk, 0.051);
    readme::assert_figure("m/s^3 at most and ", even, 0.051);
}

/// P at full throttle (the engine at its cut-off), D at full throttle for 0.77 s (a
/// revved launch), M with the foot off while the launch clutch still slips, then D (found
/// by `PROPTEST_RNG_SEED=30`).
const FOOT_LIFTED_IN_A_REVVED_LAUNCH: &[Segment] = &[
    (1061, P, 100.0, 0.0),
    (770, D, 100.0, 0.0),
    (611, M, 0.0, 0.0),
    (200, D, 0.0, 0.0),
];

/// The foot lifted during a revved launch: the clutch's torque must be gone before the
/// falling engine meets its shaft. It was not: the command, held up by the engine's
/// torque as still reported (it lags the pedal), fell at the actuator's pace, the plates
/// held 430 N when the engine crossed the shaft's speed, and the clutch torque swung from
/// +60 to -24 Nm in 0.12 s (31.2 m/s^3 after the move to D). Judged from the plant: the
/// plates' force as the engine crosses the shaft's speed, and the jerk from the move to D.
#[test]
fn the_foot_lifted_during_a_revved_launch_lets_the_clutch_go_before_the_engine_meets_the_shaft() {
    let (tr, s, end) = run(FOOT_LIFTED_IN_A_REVVED_LAUNCH, &[]);
    let (v, _) = violations(&tr, &s);
    assert!(v.is_empty(), "{v:?}");
    // The foot comes off at 2.331 s; the first sample after it with the engine at or
    // under the odd shaft's speed.
    let crossing = tr
        .samples
        .iter()
        .find(|x| x.t > 2.331 && x.engine_rpm <= x.input_rpm[0])
        .expect("the engine meets the shaft");
    let jerk = peak_jerk(&tr, &tr.jerk(), 2.942, end.as_secs_f64());
    println!(
        "engine at the shaft's speed at {:.3} s ({:.0} rpm): {:.0} N on the plates; jerk from the move to D {jerk:.2} m/s^3",
        crossing.t, crossing.engine_rpm, crossing.normal_force_n[0]
    );
    assert!(
        crossing.normal_force_n[0] < 100.0,
        "{:.0} N",
        crossing.normal_force_n[0]
    );
    assert!(jerk < 15.0, "{jerk:.2} m/s^3");
    readme::assert_figure("and the jerk from the move to D is ", jerk, 0.051);
}

/// P with the foot lifted right after a full-throttle launch, the launch clutch still
/// slipping (the engine at 5500 rpm over 700 at its shaft), then D: the release must
/// take the clutch's torque off before the engine, pulled down by it, meets the shaft.
/// It did not (found by `PROPTEST_RNG_SEED=5`, 30.1 m/s^3): the plates locked at 16
/// km/h on 80 Nm, the clutch torque swung from +105 to -90 Nm in 0.15 s, 34 to 56 m/s^3
/// over this grid whether D came or not. Then `PROPTEST_RNG_SEED=16` found a 1001 ms
/// launch, 500 ms in P, over the bound (30.4 m/s^3: the plates locked on 49 Nm), and
/// this grid's worst was 29.8: the release shed the force above the carrying force
/// first, at the whole slipping torque, and left the shaft's rise out of its time.
/// Judged from P on, pedal changes included.
#[test]
fn p_with_the_foot_lifted_during_a_launch_lets_the_clutch_go_without_a_lock() {
    let mut worst = (0.0f64, 0, 0);
    for launch in [850u64, 900, 950, 1000, 1001] {
        for p_ms in [450u64, 570, 650, 2500] {
            let segs: &[Segment] = &[
                (launch, D, 100.0, 0.0),
                (p_ms, P, 0.0, 0.0),
                (200, D, 0.0, 0.0),
            ];
            let (tr, s, end) = run(segs, &[]);
            let (v, _) = violations(&tr, &s);
            assert!(v.is_empty(), "{segs:?}: {v:?}");
            let from_p = (500 + launch) as f64 / 1000.0;
            let peak = peak_jerk(&tr, &tr.jerk(), from_p, end.as_secs_f64());
            println!(
                "launch {launch} ms, P {p_ms} ms, then D: peak jerk from P on {peak:.1} m/s^3"
            );
            if peak > worst.0 {
                worst = (peak, launch, p_ms);
            }
        }
    }
    assert!(worst.0 < JERK_BOUND, "{worst:?}");
    readme::assert_figure(
        "`p_with_the_foot_lifted_during_a_launch_lets_the_clutch_go_without_a_lock`: ",
        worst.0,
        0.051,
    );
}

/// Reverse at full throttle, held: no upshift can take the engine off its cut-off, so
/// the TCU limits its torque as it nears it (`no_upshift_rev_limit_rpm`). Before, the
/// engine met the 7000 rpm fuel cut at 54 km/h backwards; the torque step swung the half
/// shafts, they drove the engine to 7087 rpm, and the hard guard opened and closed
/// reverse's clutch (23.0 m/s^3, the motor at 92.4 W; 54.5 m/s^3 when D came as the
/// guard tripped). Judged from the
/// plant once the launch is over: the engine stays under the cut-off, each motor under
/// the 50 W it is sized for, and the car's jerk, as the torque falls, under 15 m/s^3
/// (13.0 measured, settling at 6892 rpm and 53 km/h; the release's torque fall through
/// 1st is allowed 18).
#[test]
fn reverse_at_full_throttle_settles_under_the_cut_off() {
    let (tr, _, end) = run(&[(12_000, 1, 100.0, 0.0)], &[]);
    let after_launch = tr.window(3.0, end.as_secs_f64());
    let top = tr.samples[after_launch.clone()]
        .iter()
        .fold(0.0f64, |m, x| m.max(x.engine_rpm));
    let watts = tr.samples[after_launch].iter().fold(0.0f64, |m, x| {
        m.max(x.electrical_w[0]).max(x.electrical_w[1])
    });
    let jerk = peak_jerk(&tr, &tr.jerk(), 3.0, 12.5);
    let kmh = tr.samples.last().map_or(0.0, |x| x.vehicle_mps.abs() * 3.6);
    println!("reverse held at full throttle: engine up to {top:.0} rpm, {kmh:.1} km/h, jerk {jerk:.1} m/s^3, motors up to {watts:.1} W");
    assert!(top < 7000.0, "engine at {top:.0} rpm");
    assert!(jerk < 15.0, "jerk {jerk:.1} m/s^3");
    assert!(watts < 50.0, "{watts:.1} W");
    readme::assert_figure("the engine settles at ", top, 0.51);
    readme::assert_figure("rpm, asserted under 7000; jerk ", jerk, 0.051);
}
