//! Criterion benchmarks: one plant step (1 ms, the plant's period: 10 controller periods) and
//! one second of simulated time, for the force-aided and the existing production actuator.
//! Real-time factor = 1 s / (time for 1 s of simulated time).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use dct_actuator::{ActuatorParams, ActuatorWithController, Command, Diaphragm, Variant};

fn bench(c: &mut Criterion) {
    let p = ActuatorParams::default();
    for v in [Variant::ForceAided, Variant::ExistingProduction] {
        let mut awc = ActuatorWithController::new(p.clone(), v, Diaphragm::Upward);
        let cmd = Command::Force {
            normal_force_n: 2000.0,
        };
        for _ in 0..300 {
            awc.step(1e-3, &cmd);
        }
        c.bench_function(&format!("{}: one 1 ms step", v.name()), |b| {
            b.iter(|| {
                awc.step(black_box(1e-3), black_box(&cmd));
                black_box(awc.normal_force_n())
            })
        });
        // construction (tables, the existing actuator's lever profile) is done once, outside
        let proto = ActuatorWithController::new(p.clone(), v, Diaphragm::Upward);
        c.bench_function(
            &format!("{}: 1 s simulated (1000 x 1 ms, 0->3000 N ramp)", v.name()),
            |b| {
                b.iter(|| {
                    let mut a = proto.clone();
                    for k in 0..1000 {
                        let f = 3000.0 * (k as f64 / 500.0).min(1.0);
                        a.step(1e-3, &Command::Force { normal_force_n: f });
                    }
                    black_box(a.normal_force_n())
                })
            },
        );
    }
    // The plant's pair: clutch 1 engaging while clutch 2 releases, as in a shift.
    let proto = ActuatorWithController::new(p.clone(), Variant::ForceAided, Diaphragm::Upward);
    c.bench_function("both clutch actuators (force-aided): 1 s simulated", |b| {
        b.iter(|| {
            let (mut a1, mut a2) = (proto.clone(), proto.clone());
            for k in 0..1000 {
                let f = 3000.0 * (k as f64 / 500.0).min(1.0);
                a1.step(1e-3, &Command::Force { normal_force_n: f });
                a2.step(
                    1e-3,
                    &Command::Force {
                        normal_force_n: 3000.0 - f,
                    },
                );
            }
            black_box(a1.normal_force_n() + a2.normal_force_n())
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
