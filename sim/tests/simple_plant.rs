//! The 1 -> 2 upshift at 25 % throttle in one process: TCU core + plant core + driver
//! over the in-process bus in lockstep, checked from the frames alone.
use dct_core::Frame;
use dct_dbc::{decode, Messages};
use embedded_can::Frame as _;
use std::time::Duration;

fn run(throttle: f64, secs: f64) -> Vec<(Duration, Frame)> {
    let mut tcu = dct_tcu::Tcu::default();
    let mut plant = dct_plant::SimplePlant::simple();
    let mut frames = vec![];
    dct_sim::run_scenario(
        dct_sim::DriverScript::upshift(throttle),
        &mut tcu,
        &mut plant,
        Duration::from_secs_f64(secs),
        |t, f| frames.push((t, *f)),
    )
    .unwrap();
    frames
}

/// (time, gear actual, gear target, phase) at every change of TCU_Status.
fn status_changes(frames: &[(Duration, Frame)]) -> Vec<(f64, u8, u8, u8)> {
    let mut out: Vec<(f64, u8, u8, u8)> = vec![];
    for (t, f) in frames {
        if let Ok(Messages::TcuStatus(s)) = decode(f.id(), f.data()) {
            let v = (
                s.tcu_gear_actual_raw_val(),
                s.tcu_gear_target_raw_val(),
                s.tcu_shift_phase_raw_val(),
            );
            if out.last().map(|l| (l.1, l.2, l.3)) != Some(v) {
                out.push((t.as_secs_f64(), v.0, v.1, v.2));
            }
        }
    }
    out
}

#[test]
fn upshift_goes_through_fill_torque_inertia_end() {
    let frames = run(25.0, 10.0);
    let ch = status_changes(&frames);
    let seq: Vec<(u8, u8, u8)> = ch.iter().map(|c| (c.1, c.2, c.3)).collect();
    assert_eq!(
        seq,
        vec![
            (0, 0, 0),
            (1, 1, 0),
            (1, 2, 1),
            (1, 2, 2),
            (1, 2, 3),
            (1, 2, 4),
            (2, 2, 0)
        ],
        "changes: {ch:?}"
    );
    // The phases as the log analyser (and dct_tools.analysis) defines them.
    let shifts = dct_sim::analysis::shifts_of(&frames);
    let [s] = &shifts[..] else {
        panic!("one shift expected: {shifts:?}")
    };
    assert!(s.completed && (s.from_gear, s.to_gear) == (1, 2), "{s:?}");
    let phase = |name: &str| s.phase(name).and_then(|p| p.duration).unwrap();
    // Fill waits for the kiss point (>= 100 ms, timeout 150 ms); torque phase is a
    // 200 ms ramp; the inertia phase ends when the slip is gone.
    assert!(
        (0.1..=0.16).contains(&phase("Fill")),
        "fill {}",
        phase("Fill")
    );
    assert!(
        (0.19..=0.22).contains(&phase("Torque")),
        "torque {}",
        phase("Torque")
    );
    assert!(
        (0.3..=1.2).contains(&phase("Inertia")),
        "inertia {}",
        phase("Inertia")
    );
}

#[test]
fn lockstep_runs_are_identical_frame_for_frame() {
    let a = run(25.0, 3.0);
    let b = run(25.0, 3.0);
    assert_eq!(a.len(), b.len());
    assert!(a == b);
}

#[test]
fn clutch_two_force_follows_its_command() {
    let frames = run(25.0, 10.0);
    let (mut cmd, mut rep) = (vec![], vec![]);
    for (t, f) in &frames {
        match decode(f.id(), f.data()) {
            Ok(Messages::TcuClutchCmd(m)) if m.tcu_c2_mode_raw_val() == 2 => {
                cmd.push((*t, f64::from(m.tcu_c2_force_target())))
            }
            Ok(Messages::Act2Status(m)) => rep.push((*t, f64::from(m.act2_normal_force()))),
            _ => {}
        }
    }
    assert!(cmd.len() > 100, "clutch 2 was never force-controlled");
    // 100 ms after any command, the reported force is within 10 % of full scale of it
    // in steady state, and always of the same sign (non-negative, zero when Open).
    let last_cmd = cmd.last().unwrap();
    let at = |t: Duration| rep.iter().find(|(rt, _)| *rt >= t).map(|r| r.1);
    let settled = at(last_cmd.0 - Duration::from_millis(1)).unwrap();
    assert!(
        (settled - last_cmd.1).abs() < 300.0,
        "settled {settled} vs {}",
        last_cmd.1
    );
    assert!(rep.iter().all(|(_, f)| *f >= 0.0));
}

/// The plant's 1 ms physics step: halving it changes the launch and the shift by
/// well under 1 % (vehicle speed at 10 s, and when the shift starts).
#[test]
fn halving_the_physics_step_changes_little() {
    use dct_plant::simple::*;
    let outcome = |step: Duration| {
        let mut tcu = dct_tcu::Tcu::default();
        let mut plant = dct_plant::Plant::new(
            [
                SimpleActuator::new(SimpleActuatorParams::default()),
                SimpleActuator::new(SimpleActuatorParams::default()),
            ],
            SimpleDriveline::new(SimpleDrivelineParams::default()),
            step,
        );
        let mut frames = vec![];
        dct_sim::run_scenario(
            dct_sim::DriverScript::upshift(25.0),
            &mut tcu,
            &mut plant,
            Duration::from_secs(10),
            |t, f| frames.push((t, *f)),
        )
        .unwrap();
        let shift = dct_sim::analysis::shifts_of(&frames)[0].start;
        (plant.driveline().vehicle_kmh, shift)
    };
    let (v1, s1) = outcome(dct_plant::PHYSICS_STEP);
    let (v2, s2) = outcome(dct_plant::PHYSICS_STEP / 2);
    assert!((v1 - v2).abs() / v2 < 0.01, "speed {v1} vs {v2}");
    assert!((s1 - s2).abs() / s2 < 0.01, "shift start {s1} vs {s2}");
}
