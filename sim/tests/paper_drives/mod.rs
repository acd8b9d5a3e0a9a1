//! What the paper-model property tests share (`safety_paper.rs`, `faults_paper.rs`): the
//! careless driver's timelines, how they become a script, and the engine's physical
//! limits the runs are judged against.
use dct_sim::DriverScript;
use proptest::prelude::*;
use std::time::Duration;

/// The engine's limit [rpm]: its 7000 rpm fuel cut-off plus 1.5 %. By itself it
/// overshoots the cut-off by a few rpm (7003.5 measured in N at full throttle); held at
/// the cut-off in 1st in M, the wheels drive it on, until the TCU's hard guard (7050
/// rpm at the shaft) opens the clutch, one status frame and the actuator's travel later
/// (7050.3 measured).
pub const ENGINE_LIMIT_RPM: f64 = 7100.0;
/// The plant's engine stops below 300 rpm (its `stall_rpm`). (Braking hard at 56 %
/// in 1st right after a launch takes it down to 499 rpm before the stall guard's
/// clutch has let go: under the TCU's 500 rpm hard guard, still running.)
pub const STALL_RPM: f64 = 300.0;
/// Selector raw values (DBC `DRV_Selector`): P, R, N, D, M.
pub const P: u8 = 0;
#[allow(dead_code)] // faults_paper.rs selects N only at random
pub const N: u8 = 2;
pub const D: u8 = 3;
pub const M: u8 = 4;

/// One piece of a timeline: how long [ms], the selector, throttle and brake [%].
pub type Segment = (u64, u8, f64, f64);

/// A piece of a careless drive.
pub fn segment() -> impl Strategy<Value = Segment> {
    (
        prop_oneof![200u64..1000, 1000u64..4000],
        // D and M more often than the rest: a drive, with mistakes in it.
        prop_oneof![3 => Just(D), 2 => Just(M), 1 => 0u8..5],
        prop_oneof![Just(0.0), Just(100.0), 0.0..100.0f64],
        prop_oneof![4 => Just(0.0), 1 => 0.0..60.0f64],
    )
}

/// The timeline as a script: P for half a second, then the segments; paddles at
/// the given offsets [ms].
pub fn script(segments: &[Segment], paddles: &[(u64, u8)]) -> (DriverScript, Duration) {
    let mut t = Duration::from_millis(500);
    let mut steps = vec![(Duration::ZERO, P, 0.0, 0.0)];
    for (ms, sel, thr, brk) in segments {
        steps.push((t, *sel, *thr, *brk));
        t += Duration::from_millis(*ms);
    }
    let paddles = paddles
        .iter()
        .map(|(at, r)| (Duration::from_millis(*at), *r))
        .collect();
    (DriverScript { steps, paddles }, t + Duration::from_secs(2))
}
