//! What the forged-frame tests share (`forged_lever.rs`, `forged_status.rs`): the plant's
//! physics sampled every millisecond, the instants a frame is forged at, and the
//! comparison with the same drive without the forged frame.
use dct_dbc::e2e;
use dct_plant::force_aided::PaperPlant;
use std::time::Duration;

/// The forged frame follows a genuine one by this much (a flood frame between two).
pub const AFTER: Duration = Duration::from_millis(3);
/// How long after the forged frame the physics is compared.
pub const WATCH: Duration = Duration::from_secs(1);
/// Clamp forces may differ by this much from the clean drive [N]: none of the forged
/// frame may be acted on, so the physics is the same to rounding.
pub const FORCE_TOL_N: f64 = 1.0;
/// How long each drive (the paper's upshift at 60 % pedal) runs.
pub const END: Duration = Duration::from_secs(9);

/// Both clutches' clamp forces [N] and the engaged gears (odd, even) at one instant.
pub type Sample = ([f64; 2], [u8; 2]);
/// One sample per millisecond of a drive.
pub type Trace = Vec<Sample>;

pub fn sample(plant: &PaperPlant) -> Sample {
    let force = |k| {
        plant
            .actuator_model(k)
            .map_or(0.0, |a| a.inner.normal_force_n())
    };
    ([force(0), force(1)], plant.driveline().engaged)
}

/// The alive counter after `counter`: a forged frame with it is the one a receiver
/// accepts (the genuine frame that carries it next is then a repetition).
pub fn next_counter(counter: u8) -> u8 {
    (counter + 1) % (e2e::COUNTER_MAX + 1)
}

fn first(trace: &Trace, from: usize, pred: impl Fn(&Sample) -> bool) -> usize {
    (from..trace.len())
        .find(|k| pred(&trace[*k]))
        .expect("the instant in the clean drive")
}

/// The instants to forge at [ms], from the clean drive: 300 ms into the steady 2nd gear
/// after the 1 -> 2 upshift (the odd shaft's gear out), and the 2 -> 3 upshift's torque
/// phase (both clutches clamping).
pub fn instants(clean: &Trace) -> [usize; 2] {
    let second = first(clean, 1500, |(f, g)| {
        g[0] == 0 && g[1] == 2 && f[0] < 100.0 && f[1] > 1000.0
    });
    let steady = second + 300;
    let shift = first(clean, steady, |(f, g)| {
        g[0] == 3 && f[0] > 100.0 && f[1] > 100.0
    });
    assert!(
        shift + WATCH.as_millis() as usize <= clean.len(),
        "{steady} {shift}"
    );
    [steady, shift]
}

/// How the forged drive's physics left the clean one's within `WATCH` after `at` [ms],
/// or `None` when it did not.
pub fn moved(clean: &Trace, forged: &Trace, at: usize) -> Option<String> {
    let window = at..at + WATCH.as_millis() as usize;
    let (worst, k) = window
        .clone()
        .map(|k| {
            let d = (0..2)
                .map(|c| (forged[k].0[c] - clean[k].0[c]).abs())
                .fold(0.0, f64::max);
            (d, k)
        })
        .fold((0.0, at), |a, b| if b.0 > a.0 { b } else { a });
    let gears = window.clone().find(|k| forged[*k].1 != clean[*k].1);
    (worst > FORCE_TOL_N || gears.is_some()).then(|| {
        format!(
            "clamp forces {:.0?} N against {:.0?} N at {k} ms; gears {:?}",
            forged[k].0,
            clean[k].0,
            gears.map(|k| (k, forged[k].1, clean[k].1))
        )
    })
}
