//! Tests of the 4-DOF driveline. Each prints its measured numbers (`--nocapture`).
use super::*;

const DT: f64 = 1e-3;

fn ramp(t: f64, t0: f64, t1: f64, from: f64, to: f64) -> f64 {
    if t <= t0 {
        from
    } else if t >= t1 {
        to
    } else {
        from + (to - from) * (t - t0) / (t1 - t0)
    }
}

fn finite(d: &FourDofDriveline) -> bool {
    let s = d.state();
    d.speeds_rad_s().iter().all(|w| w.is_finite())
        && s.engine_torque_nm.is_finite()
        && s.output_torque_nm.is_finite()
        && s.clutch_torque_nm.iter().all(|t| t.is_finite())
}

/// Runs `secs` from `t0` at step `dt`, inputs from `u(t)`, `watch(t, d)` after each step.
fn run(
    d: &mut FourDofDriveline,
    t0: f64,
    secs: f64,
    dt: f64,
    mut u: impl FnMut(f64) -> DrivelineInputs,
    mut watch: impl FnMut(f64, &FourDofDriveline),
) -> f64 {
    let n = (secs / dt).round() as usize;
    let mut t = t0;
    for _ in 0..n {
        let i = u(t);
        d.step(dt, &i);
        t += dt;
        watch(t, d);
    }
    t
}

/// 1st engaged with the clutches open, engine idling, car at rest.
fn in_first(p: DrivelineParams) -> FourDofDriveline {
    let mut d = FourDofDriveline::new(p);
    let u = DrivelineInputs {
        preselect: [1, 0],
        ..Default::default()
    };
    run(&mut d, 0.0, 0.3, DT, |_| u, |_, _| {});
    assert_eq!(d.state().engaged, [1, 0]);
    d
}

/// The launch of the brief: 25 % throttle, clutch 1 ramped to 3000 N over 2 s, 1st.
fn launch_inputs(t: f64) -> DrivelineInputs {
    DrivelineInputs {
        throttle_pct: 25.0,
        normal_force_n: [ramp(t, 0.0, 2.0, 0.0, 3000.0), 0.0],
        preselect: [1, 2],
        ..Default::default()
    }
}

/// Vehicle speed at 5 s [km/h], peak |half-shaft torque| [Nm], and when clutch 1 locked.
fn launch(dt: f64, substep: f64) -> (f64, f64, Option<f64>, FourDofDriveline) {
    let p = DrivelineParams {
        max_substep_s: substep,
        ..Default::default()
    };
    let mut d = in_first(p);
    let mut peak: f64 = 0.0;
    let mut lock_t = None;
    run(&mut d, 0.0, 5.0, dt, launch_inputs, |t, d| {
        peak = peak.max(d.half_shaft_torque_nm().abs());
        if lock_t.is_none() && d.state().locked[0] {
            lock_t = Some(t);
        }
        assert!(finite(d));
    });
    (d.state().vehicle_kmh, peak, lock_t, d)
}

/// The swap by hand from the end of [`launch`]: clutch 1 3000 -> 0 N while clutch 2
/// 0 -> 3000 N over 0.3 s, 1.5 s in all. Peak |half-shaft torque| [Nm] and the
/// vehicle speed at the end [km/h].
fn swap_inputs(t: f64) -> DrivelineInputs {
    let t0 = 5.0;
    DrivelineInputs {
        throttle_pct: 25.0,
        normal_force_n: [
            ramp(t, t0, t0 + 0.3, 3000.0, 0.0),
            ramp(t, t0, t0 + 0.3, 0.0, 3000.0),
        ],
        preselect: [1, 2],
        ..Default::default()
    }
}

fn swap(dt: f64, substep: f64) -> (f64, f64) {
    let (_, _, _, mut d) = launch(dt, substep);
    let mut peak: f64 = 0.0;
    run(&mut d, 5.0, 1.5, dt, swap_inputs, |_, d| {
        peak = peak.max(d.half_shaft_torque_nm().abs());
    });
    (peak, d.state().vehicle_kmh)
}

#[test]
fn idles_at_the_idle_speed_with_clutches_open() {
    let mut d = FourDofDriveline::default();
    run(
        &mut d,
        0.0,
        3.0,
        DT,
        |_| DrivelineInputs::default(),
        |_, _| {},
    );
    let s = d.state();
    println!(
        "idle {:.1} rpm, torque {:.2} Nm",
        s.engine_rpm, s.engine_torque_nm
    );
    assert!((s.engine_rpm - 800.0).abs() < 5.0, "idle {}", s.engine_rpm);
    assert_eq!(s.vehicle_kmh, 0.0);
    assert_eq!(s.locked, [false, false]);
}

#[test]
fn a_locked_clutch_holds_below_its_capacity_and_slips_above_it() {
    // 1500 N: static capacity 0.31 * 0.13 * 2 * 1500 = 120.9 Nm, kinetic 117.0 Nm.
    let mut d = in_first(DrivelineParams::default());
    let f = 1500.0;
    let cap_s = d.params().clutch_capacity_nm(f, true);
    let cap_k = d.params().clutch_capacity_nm(f, false);
    assert!((cap_s - 120.9).abs() < 0.01 && (cap_k - 117.0).abs() < 0.01);
    let mut u = DrivelineInputs {
        throttle_pct: 25.0,
        preselect: [1, 0],
        ..Default::default()
    };
    // Launch at 25 %: the clutch ramps to 1500 N and locks.
    let t = run(
        &mut d,
        0.0,
        4.0,
        DT,
        |t| DrivelineInputs {
            normal_force_n: [ramp(t, 0.0, 1.0, 0.0, f), 0.0],
            ..u
        },
        |_, _| {},
    );
    assert!(d.state().locked[0], "not locked after the launch");
    // Held 2 s at 25 %: stays locked, carrying less than its capacity.
    u.normal_force_n = [f, 0.0];
    let mut max_held: f64 = 0.0;
    let t = run(
        &mut d,
        t,
        2.0,
        DT,
        |_| u,
        |_, d| {
            assert!(
                d.state().locked[0],
                "slipped under {} Nm",
                d.state().clutch_torque_nm[0]
            );
            max_held = max_held.max(d.state().clutch_torque_nm[0].abs());
        },
    );
    println!(
        "locked: carries up to {max_held:.1} Nm < static capacity {cap_s:.1} Nm, engine {:.1} Nm",
        d.state().engine_torque_nm
    );
    assert!(max_held > 20.0 && max_held < cap_s);
    // Full throttle: the engine's torque passes the capacity, the clutch slips.
    u.throttle_pct = 100.0;
    let mut slip_at = None;
    let mut needed_before = 0.0;
    run(
        &mut d,
        t,
        1.0,
        DT,
        |_| u,
        |t, d| {
            let s = d.state();
            if slip_at.is_none() {
                if s.locked[0] {
                    needed_before = s.clutch_torque_nm[0];
                } else {
                    slip_at = Some(t);
                }
            } else {
                // Slipping: the kinetic capacity, engine faster than the shaft.
                assert!(!s.locked[0], "relocked at {t}");
                let rel = (s.clutch_torque_nm[0] - cap_k).abs() / cap_k;
                assert!(
                    rel < 1e-9,
                    "slip torque {} vs {cap_k}",
                    s.clutch_torque_nm[0]
                );
                assert!(s.engine_rpm > s.input_rpm[0]);
            }
        },
    );
    let slip_at = slip_at.expect("never slipped at full throttle");
    println!(
        "slips at {:.3} s after full throttle, last locked torque {needed_before:.1} Nm \
         (<= {cap_s:.1}), slipping torque {:.2} Nm = kinetic {cap_k:.2}, engine {:.0} rpm, \
         shaft {:.0} rpm",
        slip_at - t,
        d.state().clutch_torque_nm[0],
        d.state().engine_rpm,
        d.state().input_rpm[0]
    );
    assert!(needed_before <= cap_s + 1e-9 && needed_before > 0.9 * cap_s);
}

#[test]
fn launch_in_first_locks_and_the_engine_follows_the_wheels() {
    let (kmh, peak, lock_t, mut d) = launch(DT, 0.25e-3);
    let lock_t = lock_t.expect("clutch 1 never locked");
    // Another 2 s locked in 1st.
    let mut worst: f64 = 0.0;
    let r = d.params().overall_ratio(1).unwrap();
    let rw = d.params().tyre_radius_m;
    let v5 = d.vehicle_speed_mps();
    run(&mut d, 5.0, 2.0, DT, launch_inputs, |_, d| {
        let s = d.state();
        assert!(s.locked[0]);
        let wheel = d.vehicle_speed_mps() / rw * RPM;
        worst = worst.max((s.engine_rpm - r * wheel).abs() / (r * wheel));
    });
    let s = d.state();
    println!(
        "launch: locked at {lock_t:.3} s, {kmh:.2} km/h at 5 s, {:.2} km/h at 7 s, \
         engine {:.0} rpm = {r:.3} x wheel within {:.3} %, peak half-shaft {peak:.0} Nm",
        s.vehicle_kmh,
        s.engine_rpm,
        100.0 * worst
    );
    assert!(
        d.vehicle_speed_mps() > v5 && v5 > 1.0,
        "does not accelerate"
    );
    assert!(worst < 0.01, "engine off the wheel speed by {worst}");
    assert!(s.engine_rpm > 700.0, "engine bogged down: {}", s.engine_rpm);
}

#[test]
fn halving_the_step_changes_the_launch_little() {
    // The step of the plant (1 ms, sub-steps of 0.25 ms) against half of both.
    let (v1, t1, l1, _) = launch(DT, 0.25e-3);
    let (v2, t2, l2, _) = launch(DT / 2.0, 0.125e-3);
    let dv = (v1 - v2).abs() / v2;
    let dt = (t1 - t2).abs() / t2;
    // For the record: no sub-steps at all (1 ms).
    let (v0, t0, _, _) = launch(DT, 1e-3);
    println!(
        "convergence: v(5 s) {v1:.4} vs {v2:.4} km/h ({:.4} %), peak half-shaft {t1:.2} vs \
         {t2:.2} Nm ({:.4} %), lock {l1:?} vs {l2:?} s; without sub-steps (1 ms) {v0:.4} \
         km/h ({:.4} %), {t0:.2} Nm ({:.4} %)",
        100.0 * dv,
        100.0 * dt,
        100.0 * (v0 - v2).abs() / v2,
        100.0 * (t0 - t2).abs() / t2
    );
    assert!(dv < 0.01 && dt < 0.01);
    // And the harsher transient of the swap by hand (a tie-up overlap, then a lock-up).
    let (p1, s1) = swap(DT, 0.25e-3);
    let (p2, s2) = swap(DT / 2.0, 0.125e-3);
    let (dp, ds) = ((p1 - p2).abs() / p2, (s1 - s2).abs() / s2);
    println!(
        "swap: peak half-shaft {p1:.2} vs {p2:.2} Nm ({:.4} %), end speed {s1:.4} vs {s2:.4} \
         km/h ({:.4} %)",
        100.0 * dp,
        100.0 * ds
    );
    assert!(dp < 0.01 && ds < 0.01);
}

#[test]
fn coast_down_matches_the_road_load() {
    let mut d = FourDofDriveline::default();
    d.set_vehicle_speed_mps(100.0 / 3.6);
    let p = d.params().clone();
    run(
        &mut d,
        0.0,
        1.0,
        DT,
        |_| DrivelineInputs::default(),
        |_, _| {},
    );
    // Deceleration by a central difference over 0.2 s.
    let v0 = d.vehicle_speed_mps();
    run(
        &mut d,
        0.0,
        0.1,
        DT,
        |_| DrivelineInputs::default(),
        |_, _| {},
    );
    let v = d.vehicle_speed_mps();
    run(
        &mut d,
        0.0,
        0.1,
        DT,
        |_| DrivelineInputs::default(),
        |_, _| {},
    );
    let v1 = d.vehicle_speed_mps();
    let decel = (v0 - v1) / 0.2;
    // Everything behind the half shafts turns with the wheels (clutches open, neutral).
    let m_eff = p.mass_kg + (p.wheel_inertia + p.output_inertia()) / p.tyre_radius_m.powi(2);
    let expect = p.road_load_n(v, 0.0) / m_eff;
    let err = (decel - expect).abs() / expect;
    println!(
        "coast-down at {:.2} km/h: {decel:.4} m/s^2, road load / m_eff {expect:.4} m/s^2 \
         ({:.3} %), road load / m {:.4} m/s^2",
        v * 3.6,
        100.0 * err,
        p.road_load_n(v, 0.0) / p.mass_kg
    );
    assert!(err < 0.02);
}

#[test]
fn braked_at_rest_on_a_grade_holds_and_rolls_back_when_released() {
    let mut d = FourDofDriveline::default();
    let grade = 0.10; // rad, ~10 %
    let mut u = DrivelineInputs {
        brake_pct: 50.0,
        grade_rad: grade,
        ..Default::default()
    };
    let mut max_v: f64 = 0.0;
    run(
        &mut d,
        0.0,
        3.0,
        DT,
        |_| u,
        |_, d| {
            max_v = max_v.max(d.vehicle_speed_mps().abs());
        },
    );
    println!("braked on {grade} rad: max |v| {max_v:.3e} m/s over 3 s");
    assert!(max_v < 1e-9, "creeps: {max_v}");
    assert_eq!(d.state().vehicle_kmh, 0.0);
    u.brake_pct = 0.0;
    run(&mut d, 0.0, 1.0, DT, |_| u, |_, _| {});
    let p = d.params();
    let m_eff = p.mass_kg + (p.wheel_inertia + p.output_inertia()) / p.tyre_radius_m.powi(2);
    let a = -(p.mass_kg * G * (grade.sin() - p.rolling * grade.cos())) / m_eff;
    let v = d.vehicle_speed_mps();
    println!("released: {v:.4} m/s after 1 s, expected {a:.4} m/s");
    assert!(v < -0.5, "does not roll back: {v}");
    assert!((v - a).abs() < 0.02 * a.abs());
}

#[test]
fn synchroniser_engages_after_its_time_only_with_the_clutch_open() {
    let mut d = FourDofDriveline::default();
    // Clutch 1 closed, clutch 2 open: only the even shaft may shift.
    let mut u = DrivelineInputs {
        normal_force_n: [1000.0, 0.0],
        preselect: [1, 2],
        ..Default::default()
    };
    let mut even_at = None;
    let t = run(
        &mut d,
        0.0,
        1.0,
        DT,
        |_| u,
        |t, d| {
            if even_at.is_none() && d.state().engaged[1] == 2 {
                even_at = Some(t);
            }
            assert_eq!(d.state().engaged[0], 0, "engaged under a closed clutch");
        },
    );
    let even_at = even_at.expect("2nd never engaged");
    // Clutch 1 opens: 1st engages after the engagement time.
    u.normal_force_n = [0.0, 0.0];
    let mut odd_at = None;
    let t1 = run(
        &mut d,
        t,
        0.5,
        DT,
        |_| u,
        |t, d| {
            if odd_at.is_none() && d.state().engaged[0] == 1 {
                odd_at = Some(t);
            }
        },
    );
    let odd_at = odd_at.expect("1st never engaged") - t;
    // 2nd -> 4th: the neutral step, then the engagement.
    u.preselect = [1, 4];
    let mut neutral_at = None;
    let mut four_at = None;
    run(
        &mut d,
        t1,
        0.5,
        DT,
        |_| u,
        |t, d| {
            let e = d.state().engaged[1];
            if neutral_at.is_none() && e == 0 {
                neutral_at = Some(t - t1);
            }
            if four_at.is_none() && e == 4 {
                four_at = Some(t - t1);
            }
        },
    );
    let (neutral_at, four_at) = (neutral_at.unwrap(), four_at.unwrap());
    println!(
        "sync: 2nd after {even_at:.3} s (clutch 1 closed: 1st stayed out), 1st {odd_at:.3} s \
         after clutch 1 opened, 2 -> N {neutral_at:.3} s -> 4 {four_at:.3} s"
    );
    let p = d.params();
    let near = |x: f64, y: f64| (x - y).abs() <= 2.0 * DT;
    assert!(near(even_at, p.sync_engage_s));
    assert!(near(odd_at, p.sync_engage_s));
    assert!(near(neutral_at, p.sync_neutral_s));
    assert!(near(four_at, p.sync_neutral_s + p.sync_engage_s));
}

#[test]
fn clutch_to_clutch_swap_by_hand_ends_locked_in_second() {
    let (_, _, _, mut d) = launch(DT, 0.25e-3);
    assert!(d.state().locked[0] && d.state().engaged == [1, 2]);
    let e0 = d.energy();
    let mut min_kmh = f64::MAX;
    run(&mut d, 5.0, 1.5, DT, swap_inputs, |_, d| {
        assert!(finite(d));
        min_kmh = min_kmh.min(d.state().vehicle_kmh);
    });
    let s = d.state();
    let e = d.energy();
    let r2 = d.params().overall_ratio(2).unwrap();
    let ratio = s.engine_rpm / s.output_rpm;
    let engine_work = e.engine - e0.engine;
    let clutch_loss = -(e.friction[0] - e0.friction[0] + e.friction[1] - e0.friction[1]);
    let numerical = e.numerical - e0.numerical;
    let d_kin = e.kinetic - e0.kinetic;
    println!(
        "swap: min {min_kmh:.2} km/h, end {:.2} km/h, engine {:.0} rpm, ratio {ratio:.3} (2nd {r2:.3}), locked {:?}; \
         engine work {engine_work:.0} J, clutch heat {clutch_loss:.0} J, kinetic {d_kin:+.0} \
         J, numerical {numerical:.1} J, balance error {:.2e} J",
        s.vehicle_kmh,
        s.engine_rpm,
        s.locked,
        e.balance_error()
    );
    assert!(s.locked[1] && !s.locked[0] && s.engaged[1] == 2);
    assert!((ratio - r2).abs() < 0.01 * r2);
    assert!(e.balance_error().abs() < 1e-6 * e.engine.abs().max(1.0));
    assert!(
        e.friction.iter().all(|w| *w <= 1e-9),
        "a clutch made energy"
    );
    assert!(clutch_loss > 0.0 && d_kin < engine_work);
    assert!(numerical < 0.01 * engine_work, "numerical loss {numerical}");
}

#[test]
fn tie_up_decelerates_hard_without_blowing_up() {
    // Locked in 1st at 25 % throttle, 2nd preselected; clutch 2 is clamped to 3000 N
    // in 0.1 s while clutch 1 stays at 3000 N.
    let (_, _, _, mut d) = launch(DT, 0.25e-3);
    assert!(d.state().locked[0] && d.state().engaged == [1, 2]);
    let p = d.params().clone();
    let (r1, r2) = (p.overall_ratio(1).unwrap(), p.overall_ratio(2).unwrap());
    // The rigid prediction: clutch 1 holds (the engine is tied to the wheels in 1st),
    // clutch 2 slips at its kinetic capacity from the housing (1st-gear speed) into the
    // 2nd-gear shaft, a net braking torque T2 (r1 - r2) at the differential.
    let j_eq = (p.primary_inertia + p.secondary_inertia + p.shaft_inertia[0]) * r1 * r1
        + p.shaft_inertia[1] * r2 * r2
        + p.output_inertia()
        + p.vehicle_inertia();
    // Momentum of the whole driveline at the differential, the inertias on the engine
    // side weighted with the 1st-gear ratio: exact, whatever the springs do, while
    // clutch 1 holds. As a speed: the rigid-equivalent vehicle speed.
    let v_eq = |d: &FourDofDriveline| {
        let w = d.speeds_rad_s();
        let l = (p.primary_inertia * w[0] + p.secondary_inertia * w[1]) * r1
            + p.shaft_inertia[0] * w[2] * r1
            + p.shaft_inertia[1] * w[3] * r2
            + p.output_inertia() * w[4]
            + p.vehicle_inertia() * w[5];
        l / j_eq * p.tyre_radius_m
    };
    let v0 = d.vehicle_speed_mps();
    let u = |t: f64| DrivelineInputs {
        throttle_pct: 25.0,
        normal_force_n: [3000.0, ramp(t, 5.0, 5.1, 0.0, 3000.0)],
        preselect: [1, 2],
        ..Default::default()
    };
    let cap_k = p.clutch_capacity_nm(3000.0, false);
    let mut both = 0usize;
    let mut max_rpm: f64 = 0.0;
    let mut v_start = 0.0;
    let mut dv_pred = 0.0;
    run(&mut d, 5.0, 0.6, DT, u, |t, d| {
        assert!(finite(d));
        let s = d.state();
        max_rpm = max_rpm.max(s.engine_rpm);
        assert!(!(s.locked[0] && s.locked[1]), "both locked while moving");
        if s.clutch_torque_nm[0].abs() > 50.0 && s.clutch_torque_nm[1].abs() > 50.0 {
            both += 1;
        }
        if t > 5.1 + 1e-9 {
            // Clutch 1 holds, clutch 2 slips at its kinetic capacity.
            assert!(s.locked[0] && !s.locked[1]);
            assert!((s.clutch_torque_nm[1] - cap_k).abs() < 1e-6 * cap_k);
            let v = d.vehicle_speed_mps();
            let w = d.speeds_rad_s();
            let torque = s.engine_torque_nm * r1
                - s.clutch_torque_nm[1] * (r1 - r2)
                - p.shaft_drag * (w[2] * r1 + w[3] * r2)
                - p.road_load_n(v, 0.0) * p.tyre_radius_m;
            dv_pred += torque / j_eq * p.tyre_radius_m * DT;
        } else {
            v_start = v_eq(d);
        }
    });
    let v1 = d.vehicle_speed_mps();
    let decel = (v0 - v1) / 0.6;
    let dv = v_eq(&d) - v_start;
    let s = d.state();
    println!(
        "tie-up: {:.2} -> {:.2} km/h in 0.6 s, {decel:.2} m/s^2 (it accelerated \
         before, same throttle); over the clamped 0.5 s the rigid-equivalent speed \
         changes {dv:.4} m/s, the torque balance predicts {dv_pred:.4} m/s; clutch torques \
         {:.0} / {:.0} Nm, locked {:?}, both transmitting {both} ms, max engine {max_rpm:.0} \
         rpm",
        v0 * 3.6,
        v1 * 3.6,
        s.clutch_torque_nm[0],
        s.clutch_torque_nm[1],
        s.locked
    );
    // The car accelerated at this throttle before: slowing down at all is the tie-up's
    // braking (0.43 m/s^2 with the progressive pedal map; the torque balance below is
    // the exact check).
    assert!(decel > 0.3, "tie-up did not brake: {decel}");
    assert!(
        (dv - dv_pred).abs() < 0.005 * dv_pred.abs(),
        "{dv} vs {dv_pred}"
    );
    assert!(both > 400);
    assert!(max_rpm < 7000.0);
}

#[test]
fn tie_up_at_standstill_stalls_the_engine_with_both_clutches_locked() {
    // Braked at rest, 1st and 2nd engaged, both clutches clamped: the gearbox is locked
    // (two ratios on one housing), the engine stalls, both clutches end locked.
    let mut d = FourDofDriveline::default();
    let mut u = DrivelineInputs {
        brake_pct: 100.0,
        preselect: [1, 2],
        ..Default::default()
    };
    run(&mut d, 0.0, 0.3, DT, |_| u, |_, _| {});
    assert_eq!(d.state().engaged, [1, 2]);
    u.normal_force_n = [3000.0, 3000.0];
    let mut max_v: f64 = 0.0;
    run(
        &mut d,
        0.0,
        2.0,
        DT,
        |_| u,
        |_, d| {
            assert!(finite(d));
            max_v = max_v.max(d.vehicle_speed_mps().abs());
        },
    );
    let s = d.state();
    println!(
        "standstill tie-up: engine {:.3} rpm, locked {:?}, clutch torques {:.2} / {:.2} Nm, \
         max |v| {max_v:.2e} m/s",
        s.engine_rpm, s.locked, s.clutch_torque_nm[0], s.clutch_torque_nm[1]
    );
    assert_eq!(s.locked, [true, true]);
    assert!(s.engine_rpm.abs() < 1.0 && max_v < 1e-3);
}

#[test]
fn reverse_turns_the_output_backwards() {
    let mut d = FourDofDriveline::default();
    run(
        &mut d,
        0.0,
        4.0,
        DT,
        |t| DrivelineInputs {
            throttle_pct: 20.0,
            normal_force_n: [0.0, ramp(t, 0.3, 2.0, 0.0, 2000.0)],
            preselect: [0, 7],
            ..Default::default()
        },
        |_, _| {},
    );
    let s = d.state();
    println!(
        "reverse: {:.3} m/s, engaged {:?}",
        d.vehicle_speed_mps(),
        s.engaged
    );
    assert_eq!(s.engaged, [0, 7]);
    assert!(d.vehicle_speed_mps() < -0.5 && s.vehicle_kmh > 1.8);
}

#[test]
fn the_torque_limit_caps_the_engine() {
    let mut d = FourDofDriveline::default();
    d.set_torque_limit(Some(30.0));
    let u = DrivelineInputs {
        throttle_pct: 100.0,
        ..Default::default()
    };
    run(
        &mut d,
        0.0,
        0.5,
        DT,
        |_| u,
        |_, d| {
            assert!(d.state().engine_torque_nm <= 30.0 + 1e-9);
        },
    );
    let s = d.state();
    println!(
        "limited: {:.1} Nm, throttle actual {:.1} %",
        s.engine_torque_nm, s.throttle_pct
    );
    assert!(s.engine_torque_nm > 29.0 && s.throttle_pct < 100.0);
    d.set_torque_limit(None);
    run(&mut d, 0.0, 0.01, DT, |_| u, |_, _| {});
    assert!(d.state().engine_torque_nm > 30.0);
}
