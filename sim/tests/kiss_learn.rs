//! UDS 0x31 LearnKissPoints against the paper plant in closed loop: a tester on the
//! lockstep bus starts the routine with the car standing in P, the TCU runs the
//! procedure over the bus, and what it learns is judged against where the plant's
//! physics puts each clutch's kiss point, new and with worn linings
//! (`plant --clutch-wear`). The README's table comes from `kiss_table`.
#[allow(dead_code)] // each test file uses part of it
mod tester;

use dct_actuator::Variant;
use dct_plant::force_aided::paper_plant_worn;
use dct_sim::paper::paper_calibration;
use std::time::Duration;
use tester::{Req, Sample, Tester};

/// Selector raw values (DBC `DRV_Selector`).
const P: u8 = 0;
const D: u8 = 3;

fn ms(n: u64) -> Duration {
    Duration::from_millis(n)
}

struct Run {
    tester: Tester,
    samples: Vec<Sample>,
    true_kiss: [f64; 2],
    tcu: dct_tcu::Tcu,
}

/// The driver's `steps` (from, selector, throttle %); at 1 s the tester unlocks and
/// starts LearnKissPoints; `extra` requests after.
fn run(
    wear_mm: [f64; 2],
    steps: Vec<(Duration, u8, f64)>,
    extra: Vec<(Duration, Req)>,
    end: Duration,
) -> Run {
    let mut plan = tester::unlock_at_1s();
    plan.push((ms(1030), Req::Raw(vec![0x31, 0x01, 0x02, 0x01])));
    plan.extend(extra);
    let vehicle = dct_vehicle::Vehicle::builtin();
    let mut plant = paper_plant_worn(&vehicle, Variant::ForceAided, wear_mm);
    let true_kiss = [0, 1].map(|k| {
        plant
            .actuator_model(k)
            .expect("paper actuator")
            .true_kiss_angle_rad()
    });
    let (tcu, tester, samples) = tester::run_paper(&mut plant, steps, plan, end);
    Run {
        tester,
        samples,
        true_kiss,
        tcu,
    }
}

/// Every answer to 0x31 from `from` on.
fn routine_answers(t: &Tester, from: Duration) -> Vec<(Duration, Vec<u8>)> {
    tester::answers_to(t, 0x31, from)
}

/// The two kiss points [rad] of a 71 01/03 0201 record (sint x 0.01 rad).
fn kiss_of(record: &[u8]) -> [f64; 2] {
    [5, 7].map(|i| f64::from(i16::from_be_bytes([record[i], record[i + 1]])) * 0.01)
}

/// Judged from the plant: the car never moved, the engine kept running, and no clutch
/// was pressed on a shaft with a gear in.
fn assert_safe(s: &[Sample]) {
    tester::assert_car_held(s);
    for x in s {
        assert!(x.engine_rpm > 600.0, "the engine fell: {x:?}");
    }
}

/// Learns with the linings worn by `wear_mm`: (true, learned) kiss points, and when
/// the final answer came.
fn learn(wear_mm: [f64; 2]) -> ([f64; 2], [f64; 2], Duration) {
    let r = run(wear_mm, vec![(Duration::ZERO, P, 0.0)], vec![], ms(16_000));
    assert_safe(&r.samples);
    let answers = routine_answers(&r.tester, ms(1030));
    let (last_t, last) = answers.last().expect("an answer").clone();
    assert_eq!(last[..5], [0x71, 0x01, 0x02, 0x01, 0x00], "{answers:02X?}");
    // 0x78 at once, then every 2.5 s (half P2*) until the final answer.
    assert_eq!(answers[0], (ms(1030), vec![0x7F, 0x31, 0x78]));
    for (i, (t, a)) in answers[..answers.len() - 1].iter().enumerate() {
        assert_eq!(a, &[0x7F, 0x31, 0x78]);
        assert_eq!(*t, ms(1030 + 2500 * i as u64), "{answers:02X?}");
    }
    let learned = kiss_of(&last);
    // The strategy's fills aim there from now on.
    let cal = r.tcu.strategy().calibration();
    for (k, l) in learned.iter().enumerate() {
        assert!((cal.kiss(k) - l).abs() < 0.006, "{k}: {}", cal.kiss(k));
    }
    (r.true_kiss, learned, last_t)
}

#[test]
fn learns_each_kiss_point_within_0_1_rad_new_and_worn() {
    for wear in [[0.0, 0.0], [0.04, 0.10]] {
        let (truth, learned, done) = learn(wear);
        eprintln!("wear {wear:?} mm: true {truth:.3?}, learned {learned:.2?} at {done:?}");
        for k in 0..2 {
            // The bound is 0.5 rad; the procedure does better (see kiss_table).
            assert!(
                (learned[k] - truth[k]).abs() < 0.1,
                "clutch {}: learned {:.3} rad, plates touch at {:.3} rad",
                k + 1,
                learned[k],
                truth[k]
            );
        }
        assert!(done < ms(16_000));
    }
}

#[test]
fn moving_the_selector_aborts_the_run_and_keeps_the_kiss_points() {
    // D at 3 s, while clutch 1 is being closed: the start is answered 0x22, the
    // results say aborted (04), nothing learned, the car drives off as usual.
    let steps = vec![
        (Duration::ZERO, P, 0.0),
        (ms(3000), D, 0.0),
        (ms(3500), D, 20.0),
    ];
    let results = (ms(4000), Req::Raw(vec![0x31, 0x03, 0x02, 0x01]));
    let r = run([0.0; 2], steps, vec![results], ms(6000));
    let answers = routine_answers(&r.tester, ms(1030));
    assert_eq!(answers[1].1, [0x7F, 0x31, 0x22], "{answers:02X?}");
    // The control step after the driver's frame: within two cycles.
    assert!(answers[1].0 <= ms(3020), "{answers:02X?}");
    let (_, res) = &answers[2];
    assert_eq!(res[..5], [0x71, 0x03, 0x02, 0x01, 0x04]);
    let profile = paper_calibration(Variant::ForceAided).kiss_angle_rad;
    assert!(
        kiss_of(res).iter().all(|k| (k - profile).abs() < 0.006),
        "{res:02X?}"
    );
    assert_eq!(r.tcu.strategy().calibration().learned_kiss_rad, [None; 2]);
    let end = r.samples.last().expect("sampled");
    assert!(
        end.vehicle_mps > 1.0,
        "the car drives off after the abort: {end:?}"
    );
}

#[test]
fn a_start_outside_its_conditions_is_refused_at_once() {
    // In D: 0x22 with no 0x78; results before any run: 0x24.
    let steps = vec![(Duration::ZERO, D, 0.0)];
    let results = (ms(1100), Req::Raw(vec![0x31, 0x03, 0x02, 0x01]));
    let r = run([0.0; 2], steps, vec![results], ms(1200));
    let answers = routine_answers(&r.tester, ms(1030));
    assert_eq!(
        answers,
        vec![
            (ms(1030), vec![0x7F, 0x31, 0x22]),
            (ms(1100), vec![0x7F, 0x31, 0x24])
        ]
    );
}

const TABLE_BEGIN: &str =
    "<!-- kiss-point table: generated by sim/tests/kiss_learn.rs (readme_kiss_table_is_a_fresh_run) -->\n";
const TABLE_END: &str = "<!-- end of kiss-point table -->";

/// The README's table of LearnKissPoints against the plant's physics, both clutches
/// worn alike: every learned point within 0.1 rad of where the plates touch (the
/// tolerance the table states), and the README's copy what this run gives.
/// `DCT_UPDATE_README=1` writes the fresh table into the README.
#[test]
fn readme_kiss_table_is_a_fresh_run() {
    let mut table = String::from(
        "| lining wear [mm] | clutch | plates touch [rad] | learned [rad] | error [rad] | answered after [s] |\n|---|---|---|---|---|---|\n",
    );
    let mut touch = Vec::new();
    for wear in [0.0, 0.02, 0.04, 0.08, 0.15] {
        let (truth, learned, done) = learn([wear, wear]);
        touch.push((wear, truth[0]));
        for k in 0..2 {
            let error = learned[k] - truth[k];
            assert!(
                error.abs() < 0.1,
                "wear {wear} mm, clutch {}: {error:+.3} rad",
                k + 1
            );
            table.push_str(&format!(
                "| {wear:.2} | {} | {:.3} | {:.2} | {error:+.3} | {:.2} |\n",
                k + 1,
                truth[k],
                learned[k],
                (done - ms(1030)).as_secs_f64()
            ));
        }
    }
    dct_sim::readme::check_generated_block(
        concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md"),
        TABLE_BEGIN,
        TABLE_END,
        &table,
        "DCT_UPDATE_README=1 cargo test --release -p dct-sim --test kiss_learn readme",
    );
    // The README's summary of the table: how much later wear makes the plates touch.
    let (first, last) = (touch[0], touch[touch.len() - 1]);
    let per_mm = (last.1 - first.1) / (last.0 - first.0);
    let said = dct_sim::readme::number_after("each kiss point later by about");
    assert!(
        (said - per_mm).abs() <= 0.5,
        "README: about {said} rad/mm; this run: {per_mm:.2} rad/mm"
    );
}

#[test]
fn a_stop_is_answered_and_then_the_pending_start() {
    // Stopped at 2 s (clutch 1 closing): the stop's own answer, then the start's,
    // both with status 02; nothing learned.
    let stop = (ms(2000), Req::Raw(vec![0x31, 0x02, 0x02, 0x01]));
    let r = run(
        [0.0; 2],
        vec![(Duration::ZERO, P, 0.0)],
        vec![stop],
        ms(3000),
    );
    let answers = routine_answers(&r.tester, ms(1030));
    let heads: Vec<Vec<u8>> = answers
        .iter()
        .map(|(_, a)| a[..5.min(a.len())].to_vec())
        .collect();
    assert_eq!(
        heads,
        vec![
            vec![0x7F, 0x31, 0x78],
            vec![0x71, 0x02, 0x02, 0x01, 0x02],
            vec![0x71, 0x01, 0x02, 0x01, 0x02]
        ],
        "{answers:02X?}"
    );
    assert_eq!(r.tcu.strategy().calibration().learned_kiss_rad, [None; 2]);
    tester::assert_car_held(&r.samples);
}

#[test]
fn a_new_clutch_is_found_after_a_worn_one_and_the_record_keeps_what_the_run_found() {
    // The TCU remembers worn clutches (12.10 rad learned), the plant's are new: the
    // search starts at 6 rad, not 2 rad short of 12.1 where new plates press.
    let mut tcu = dct_tcu::Tcu::new(paper_calibration(Variant::ForceAided));
    let mut image = tcu.nvm();
    image.learned_kiss_rad = Some([12.1, 12.1]);
    tcu.restore(Duration::ZERO, &image);
    let mut plan = tester::unlock_at_1s();
    plan.push((ms(1030), Req::Raw(vec![0x31, 0x01, 0x02, 0x01])));
    // After the run: the kiss point written by hand (7.50 rad), then the results and
    // the DIDs in use.
    plan.push((ms(8000), Req::Raw(vec![0x2E, 0x01, 0x30, 0x02, 0xEE])));
    plan.push((ms(8010), Req::Raw(vec![0x31, 0x03, 0x02, 0x01])));
    plan.push((ms(8020), Req::Raw(vec![0x22, 0x01, 0x31])));
    let vehicle = dct_vehicle::Vehicle::builtin();
    let mut plant = paper_plant_worn(&vehicle, Variant::ForceAided, [0.0; 2]);
    let truth = plant
        .actuator_model(0)
        .expect("paper actuator")
        .true_kiss_angle_rad();
    let steps = vec![(Duration::ZERO, P, 0.0)];
    let (_, t, s) = tester::run_paper_with(tcu, &mut plant, steps, plan, ms(8100));
    assert_safe(&s);
    let answers = routine_answers(&t, ms(1030));
    let done = answers
        .iter()
        .find(|(_, a)| a[..2] == [0x71, 0x01])
        .expect("completed");
    assert_eq!(done.1[4], 0x00, "{answers:02X?}");
    let learned = kiss_of(&done.1);
    assert!(
        learned.iter().all(|k| (k - truth).abs() < 0.1),
        "{learned:?} vs {truth}"
    );
    // The record still says what the run found; the DID what is in use now.
    let (_, results) = answers.last().expect("results");
    assert_eq!(results[..5], [0x71, 0x03, 0x02, 0x01, 0x00]);
    assert_eq!(kiss_of(results), learned);
    let did = tester::answers_to(&t, 0x22, ms(8020));
    assert_eq!(did[0].1, [0x62, 0x01, 0x31, 0x02, 0xEE]);
}
