//! UDS 0x2E of the upshifts' phase times (TorquePhaseTime, InertiaPhaseTime) against
//! the paper plant in closed loop, with a tester on the lockstep bus, judged from the
//! plant's clutch torques: the handover of the 1 -> 2 upshift lasts what was written.
#[allow(dead_code)] // each test file uses part of it
mod tester;

use dct_actuator::Variant;
use dct_plant::force_aided::paper_plant;
use std::time::Duration;
use tester::{Req, Sample, Tester};

const P: u8 = 0;
const D: u8 = 3;

fn ms(n: u64) -> Duration {
    Duration::from_millis(n)
}

/// Standing in P, the tester writes `writes` at 1.05 s on; D at 2 s, 25 % from 2.3 s:
/// the 1 -> 2 upshift comes at about 6.8 s.
fn run(writes: Vec<Vec<u8>>) -> (Tester, Vec<Sample>) {
    let mut plan = tester::unlock_at_1s();
    for (n, w) in writes.into_iter().enumerate() {
        plan.push((ms(1050 + 10 * n as u64), Req::Raw(w)));
    }
    let steps = vec![
        (Duration::ZERO, P, 0.0),
        (ms(2000), D, 0.0),
        (ms(2300), D, 25.0),
    ];
    let mut plant = paper_plant(Variant::ForceAided);
    let (_, t, s) = tester::run_paper(&mut plant, steps, plan, ms(9500));
    (t, s)
}

/// The 1 -> 2 upshift as the plant's clutches did it [s]: the torque phase from the
/// on-coming clutch 2's first torque (over 5 Nm) until it carries the engine's
/// torque (90 %), the inertia phase from the off-going clutch 1's last torque (under
/// 1 Nm) to clutch 2's lock.
fn handover(s: &[Sample]) -> (f64, f64) {
    let after = |t0: f64, f: &dyn Fn(&Sample) -> bool| {
        s.iter()
            .find(|x| x.t > t0 && f(x))
            .map(|x| x.t)
            .expect("the upshift happens")
    };
    let on = after(4.0, &|x| x.clutch_torque_nm[1] > 5.0);
    let carries = after(on, &|x| x.clutch_torque_nm[1] >= 0.9 * x.engine_torque_nm);
    let off = after(on, &|x| x.clutch_torque_nm[0].abs() < 1.0);
    let lock = after(off, &|x| x.locked[1]);
    (carries - on, lock - off)
}

#[test]
fn written_phase_times_set_the_upshift_handover_the_plant_sees() {
    let (_, default) = run(vec![]);
    // 300 ms (raw 012C) and 900 ms (raw 0384), from 200 and 700.
    let (t, written) = run(vec![
        vec![0x2E, 0x01, 0x33, 0x01, 0x2C],
        vec![0x2E, 0x01, 0x34, 0x03, 0x84],
        vec![0x22, 0x01, 0x33, 0x01, 0x34],
    ]);
    let answers = tester::answers_to(&t, 0x2E, ms(1050));
    assert_eq!(
        answers.iter().map(|(_, a)| a.clone()).collect::<Vec<_>>(),
        vec![vec![0x6E, 0x01, 0x33], vec![0x6E, 0x01, 0x34]]
    );
    let read = tester::answers_to(&t, 0x22, ms(1050));
    assert_eq!(
        read[0].1,
        [0x62, 0x01, 0x33, 0x01, 0x2C, 0x01, 0x34, 0x03, 0x84]
    );
    let (d, w) = (handover(&default), handover(&written));
    eprintln!("torque, inertia phase [s]: default {d:.3?}, written {w:.3?}");
    // 100 ms and 200 ms more were written; the plant's handover follows within half
    // of that (measured: +80 ms and +270 ms; the inertia plan's slip ramp is longer
    // as a whole).
    assert!(
        (w.0 - d.0 - 0.100).abs() <= 0.05,
        "torque phase {d:?} -> {w:?}"
    );
    assert!(
        (w.1 - d.1 - 0.200).abs() <= 0.10,
        "inertia phase {d:?} -> {w:?}"
    );
    // The README gives what this run measures, to the millisecond step of the samples.
    dct_sim::readme::assert_figure("the on-coming clutch takes", 1e3 * (w.0 - d.0), 1.5);
    dct_sim::readme::assert_figure("torque and locks", 1e3 * (w.1 - d.1), 1.5);
}

#[test]
fn phase_times_are_written_only_standing_and_within_their_range() {
    // 99 ms and 1501 ms: out of range; in D: conditions.
    let (t, _) = run(vec![
        vec![0x2E, 0x01, 0x33, 0x00, 0x63],
        vec![0x2E, 0x01, 0x34, 0x05, 0xDD],
    ]);
    let nrcs: Vec<Vec<u8>> = tester::answers_to(&t, 0x2E, ms(1050))
        .into_iter()
        .map(|(_, a)| a)
        .collect();
    assert_eq!(nrcs, vec![vec![0x7F, 0x2E, 0x31], vec![0x7F, 0x2E, 0x31]]);
    let mut plan = tester::unlock_at_1s();
    plan.push((ms(3000), Req::Raw(vec![0x2E, 0x01, 0x33, 0x01, 0x2C])));
    let mut plant = paper_plant(Variant::ForceAided);
    let steps = vec![(Duration::ZERO, P, 0.0), (ms(2000), D, 25.0)];
    let (_, t, _) = tester::run_paper(&mut plant, steps, plan, ms(3100));
    assert_eq!(
        tester::answers_to(&t, 0x2E, ms(3000))[0].1,
        [0x7F, 0x2E, 0x22]
    );
}
