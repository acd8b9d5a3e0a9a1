//! Real-time factor of the closed loop (TCU core + paper plant + scripted driver over
//! the in-process bus): the full-throttle launch from standstill to 100 km/h (10 s of
//! simulated time, three upshifts), and the 25 % one (65 s, four upshifts).
//! Real-time factor = simulated time / wall time of one run; printed after criterion's
//! own figures (`cargo bench -p dct-sim --bench closed_loop`).
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use dct_actuator::Variant;
use dct_sim::paper::{paper_calibration, run_script};
use dct_sim::DriverScript;
use std::time::{Duration, Instant};

fn launch(throttle: f64, secs: u64) -> f64 {
    let script = DriverScript {
        steps: vec![
            (Duration::ZERO, 0, 0.0, 0.0),
            (Duration::from_millis(500), 3, 0.0, 0.0),
            (Duration::from_millis(1000), 3, throttle, 0.0),
        ],
        paddles: Vec::new(),
    };
    let tr = run_script(
        Variant::ForceAided,
        paper_calibration(Variant::ForceAided),
        script,
        Duration::from_secs(secs),
        // sampled every 10 ms (the bus cycle); the plant integrates at its own step
        Duration::from_millis(10),
    )
    .expect("in-process bus");
    let v = tr.samples.last().map_or(0.0, |s| s.vehicle_mps * 3.6);
    assert!(v >= 100.0, "{throttle} %: {v:.1} km/h after {secs} s");
    v
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("closed loop");
    g.sample_size(10);
    for (throttle, secs) in [(100.0, 10u64), (25.0, 66)] {
        g.bench_function(
            format!("launch to 100 km/h at {throttle} % ({secs} s simulated)"),
            |b| b.iter(|| black_box(launch(throttle, secs))),
        );
    }
    g.finish();
    for (throttle, secs) in [(100.0, 10u64), (25.0, 66)] {
        let n = 5;
        let t0 = Instant::now();
        for _ in 0..n {
            black_box(launch(throttle, secs));
        }
        let wall = t0.elapsed().as_secs_f64() / f64::from(n);
        println!(
            "real-time factor, launch to 100 km/h at {throttle} %: {:.0} ({secs} s simulated in {:.1} ms)",
            secs as f64 / wall,
            wall * 1e3
        );
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
