//! Issue #3 "Done when" items, each with its tolerance. Response time = 2 % settling time
//! (see `experiments` module docs).

use dct_actuator::experiments::{self as ex};
use dct_actuator::stability;
use dct_actuator::{Actuator, ActuatorParams, ActuatorWithController, Command, Diaphragm, Variant};

const DIAS: [Diaphragm; 2] = [Diaphragm::Upward, Diaphragm::Downward];

fn paper_times(d: Diaphragm) -> (f64, f64, f64) {
    match d {
        Diaphragm::Upward => (0.160, 0.205, 24.0),
        Diaphragm::Downward => (0.180, 0.220, 19.0),
    }
}

#[test]
fn step_36_rad_gives_3000_n_and_saturates_the_current_at_8_a() {
    let p = ActuatorParams::default();
    for d in DIAS {
        for v in [Variant::ForceAided, Variant::NoSpring] {
            let r = ex::step_response(&p, v, d);
            assert!(
                (r.final_normal_force_n - 3000.0).abs() < 0.02 * 3000.0,
                "{v:?} {d:?}: final normal force {:.0} N",
                r.final_normal_force_n
            );
            // the current reference sits at the limit for a good part of the step and the
            // current follows it (within the current loop's small overshoot)
            assert!(
                r.time_at_limit_s > 0.03,
                "{v:?} {d:?}: {:.1} ms at the limit",
                r.time_at_limit_s * 1e3
            );
            assert!(
                r.peak_current_a > 7.6 && r.peak_current_a < 8.6,
                "{v:?} {d:?}: peak current {:.2} A",
                r.peak_current_a
            );
        }
    }
}

#[test]
fn step_response_times_within_10_percent_of_the_paper() {
    let p = ActuatorParams::default();
    for d in DIAS {
        let (tw, two, _) = paper_times(d);
        let w = ex::step_response(&p, Variant::ForceAided, d).response_time_s;
        let wo = ex::step_response(&p, Variant::NoSpring, d).response_time_s;
        let (w, wo) = (w.expect("settles"), wo.expect("settles"));
        assert!(
            (w / tw - 1.0).abs() <= 0.10,
            "{d:?} with spring: {:.1} ms vs {:.0} ms",
            w * 1e3,
            tw * 1e3
        );
        assert!(
            (wo / two - 1.0).abs() <= 0.10,
            "{d:?} without spring: {:.1} ms vs {:.0} ms",
            wo * 1e3,
            two * 1e3
        );
    }
}

#[test]

fn spring_reduction_of_the_response_time_within_5_points() {
    let p = ActuatorParams::default();
    for d in DIAS {
        let (_, _, red_paper) = paper_times(d);
        let w = ex::step_response(&p, Variant::ForceAided, d)
            .response_time_s
            .expect("settles");
        let wo = ex::step_response(&p, Variant::NoSpring, d)
            .response_time_s
            .expect("settles");
        let red = (1.0 - w / wo) * 100.0;
        assert!(
            (red - red_paper).abs() <= 5.0,
            "{d:?}: reduction {red:.1} % vs {red_paper:.0} %"
        );
    }
}

#[test]

fn engagement_torque_saving_30_percent_and_growing_with_force() {
    let p = ActuatorParams::default();
    for d in DIAS {
        let w = ex::engagement(&p, Variant::ForceAided, d);
        let wo = ex::engagement(&p, Variant::NoSpring, d);
        // both follow the same force profile
        let fw = w
            .iter()
            .find(|s| s.t >= 1.25)
            .map(|s| s.normal_force)
            .unwrap_or(0.0);
        let fwo = wo
            .iter()
            .find(|s| s.t >= 1.25)
            .map(|s| s.normal_force)
            .unwrap_or(0.0);
        assert!(
            (fw - 3000.0).abs() < 60.0 && (fwo - 3000.0).abs() < 60.0,
            "{d:?}: {fw:.0} / {fwo:.0} N"
        );
        for (name, win) in [
            ("engagement", ex::ENGAGE_WINDOW),
            ("disengagement", ex::DISENGAGE_WINDOW),
        ] {
            let s = ex::torque_saving(&w, &wo, win) * 100.0;
            assert!((s - 30.0).abs() <= 5.0, "{d:?} {name}: saving {s:.1} %");
        }
        let d1 =
            ex::mean_abs_torque(&wo, ex::PLATEAU_1000) - ex::mean_abs_torque(&w, ex::PLATEAU_1000);
        let d3 =
            ex::mean_abs_torque(&wo, ex::PLATEAU_3000) - ex::mean_abs_torque(&w, ex::PLATEAU_3000);
        assert!(
            d1 > 0.0 && d3 > d1,
            "{d:?}: saved {d1:.4} N m at 1000 N, {d3:.4} N m at 3000 N"
        );
    }
}

#[test]
fn disturbance_force_aided_recovers_existing_loses_with_downward() {
    let p = ActuatorParams::default();
    for d in DIAS {
        let fa = ex::disturbance(&p, Variant::ForceAided, d);
        // the pulse must really move the lever (without it the deviation is exactly 0: stiction)
        assert!(
            fa.max_angle_deviation_rad > 0.01,
            "{d:?}: the disturbance did not move the force-aided lever ({:.4} rad)",
            fa.max_angle_deviation_rad
        );
        assert!(
            fa.recovered,
            "{d:?}: force-aided did not recover (final {:.0} N)",
            fa.final_force_n
        );
    }
    let up = ex::disturbance(&p, Variant::ExistingProduction, Diaphragm::Upward);
    assert!(
        up.recovered,
        "existing + upward should recover (final {:.0} N)",
        up.final_force_n
    );
    let down = ex::disturbance(&p, Variant::ExistingProduction, Diaphragm::Downward);
    assert!(
        !down.recovered,
        "existing + downward should lose its equilibrium"
    );
    assert!(
        (down.final_force_n - down.equilibrium_force_n).abs() > 0.2 * down.equilibrium_force_n,
        "existing + downward: final {:.0} N vs {:.0} N",
        down.final_force_n,
        down.equilibrium_force_n
    );
}

#[test]
fn eigenvalues_agree_with_the_disturbance_test() {
    let p = ActuatorParams::default();
    for d in DIAS {
        for v in [Variant::ForceAided, Variant::ExistingProduction] {
            let awc = ActuatorWithController::new(p.clone(), v, d);
            let (th, phi) = ex::equilibrium_for_force(&awc, ex::disturbance_equilibrium_force(&p));
            let e = stability::linearise(awc.actuator(), th, phi);
            let r = ex::disturbance(&p, v, d);
            assert_eq!(
                e.stable(),
                r.recovered,
                "{v:?} {d:?}: max Re {:.2} but recovered = {}",
                e.max_real,
                r.recovered
            );
            if !e.stable() {
                // the deviation grows at the rate of the unstable eigenvalue
                let g = r.growth_rate_per_s.expect("deviation grows");
                assert!(
                    (g / e.max_real - 1.0).abs() < 0.3,
                    "{v:?} {d:?}: growth {g:.1} 1/s vs eigenvalue {:.1} 1/s",
                    e.max_real
                );
            }
        }
    }
}

#[test]
fn stability_along_the_travel() {
    let p = ActuatorParams::default();
    for d in DIAS {
        let fa = stability::scan(&p, Variant::ForceAided, d);
        assert!(
            fa.iter().all(|e| e.stable()),
            "force-aided {d:?} has unstable equilibria"
        );
    }
    let up = stability::scan(&p, Variant::ExistingProduction, Diaphragm::Upward);
    assert!(up
        .iter()
        .filter(|e| e.normal_force_n > 0.0)
        .all(|e| e.stable()));
    let down = stability::scan(&p, Variant::ExistingProduction, Diaphragm::Downward);
    let unstable: Vec<_> = down.iter().filter(|e| !e.stable()).collect();
    assert!(
        !unstable.is_empty(),
        "existing + downward should have unstable equilibria"
    );
    // the unstable ones are on the falling segment of the piston force
    let act = Actuator::new(p.clone(), Variant::ExistingProduction, Diaphragm::Downward);
    for e in unstable {
        let slope = act.diaphragm_model().piston.slope(e.piston_mm * 1e-3);
        assert!(
            slope < 0.0,
            "unstable at {:.3} mm where the slope is {slope:.0} N/m",
            e.piston_mm
        );
    }
}

#[test]
fn convergence_halving_the_step_changes_response_time_and_peak_current_under_1_percent() {
    let p1 = ActuatorParams::default();
    let mut p2 = p1.clone();
    p2.integration.substeps_per_period *= 2;
    p2.integration.existing_lever_substeps *= 2;
    let mut worst = [0.0f64; 2];
    for d in DIAS {
        for v in [Variant::ForceAided, Variant::NoSpring] {
            let a = ex::step_response(&p1, v, d);
            let b = ex::step_response(&p2, v, d);
            let (ta, tb) = (
                a.response_time_s.expect("settles"),
                b.response_time_s.expect("settles"),
            );
            worst[0] = worst[0].max(100.0 * (ta / tb - 1.0).abs());
            worst[1] = worst[1].max(100.0 * (a.peak_current_a / b.peak_current_a - 1.0).abs());
            assert!(
                (ta / tb - 1.0).abs() < 0.01,
                "{v:?} {d:?}: {:.2} vs {:.2} ms",
                ta * 1e3,
                tb * 1e3
            );
            assert!(
                (a.peak_current_a / b.peak_current_a - 1.0).abs() < 0.01,
                "{v:?} {d:?}: {:.3} vs {:.3} A",
                a.peak_current_a,
                b.peak_current_a
            );
        }
    }
    // The README's figures are this run's largest changes, to their two decimals.
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md"))
        .expect("README.md");
    let readme = readme.split_whitespace().collect::<Vec<_>>().join(" ");
    let said: Vec<f64> = readme
        .split_once("halving it changes the response time by ")
        .and_then(|(_, rest)| rest.split_once(" %."))
        .map(|(s, _)| {
            s.split(|c: char| !(c.is_ascii_digit() || c == '.'))
                .filter_map(|w| w.parse().ok())
                .collect()
        })
        .expect("the README states the convergence check's figures");
    assert_eq!(said.len(), 2, "{said:?}");
    assert!(
        (said[0] - worst[0]).abs() < 0.0051 && (said[1] - worst[1]).abs() < 0.0051,
        "README {said:?} %, this run {worst:.3?} %"
    );
}

#[test]
fn convergence_of_the_existing_actuator_lever() {
    // the existing actuator's fast lever mode: the unstable growth rate with h and h/2
    let p1 = ActuatorParams::default();
    let mut p2 = p1.clone();
    p2.integration.substeps_per_period *= 2;
    p2.integration.existing_lever_substeps *= 2;
    let g1 = ex::growth_rate(&p1, Variant::ExistingProduction, Diaphragm::Downward).expect("grows");
    let g2 = ex::growth_rate(&p2, Variant::ExistingProduction, Diaphragm::Downward).expect("grows");
    assert!((g1 / g2 - 1.0).abs() < 0.03, "{g1:.1} vs {g2:.1} 1/s");
}

#[test]
fn step_handles_any_dt_the_same_way() {
    let p = ActuatorParams::default();
    let cmd = Command::Force {
        normal_force_n: 2000.0,
    };
    let mut a = ActuatorWithController::new(p.clone(), Variant::ForceAided, Diaphragm::Upward);
    let mut b = a.clone();
    for _ in 0..200 {
        a.step(1e-3, &cmd);
    }
    for _ in 0..800 {
        b.step(2.5e-4, &cmd);
    }
    assert!((a.motor_angle_rad() - b.motor_angle_rad()).abs() < 1e-9);
    assert!(
        (a.normal_force_n() - 2000.0).abs() < 40.0,
        "{:.0} N",
        a.normal_force_n()
    );
}

#[test]
fn stick_slip_is_a_state() {
    let p = ActuatorParams::default();
    let mut act = Actuator::new(p.clone(), Variant::NoSpring, Diaphragm::Upward);
    // hold at 20 rad; a small voltage change within the static band keeps it stuck exactly
    act.set_rest(20.0, 0.0);
    let v = act.voltage_v();
    act.step(0.05, v * 1.05);
    assert!(act.drive_state().stuck);
    assert_eq!(act.motor_speed_rad_s(), 0.0);
    assert_eq!(act.motor_angle_rad(), 20.0);
    // a large voltage breaks it away
    act.step(0.01, 6.0);
    assert!(!act.drive_state().stuck);
    assert!(act.motor_angle_rad() > 20.0);
}

#[test]
fn open_command_releases_the_clutch() {
    let p = ActuatorParams::default();
    let mut a = ActuatorWithController::new(p, Variant::ForceAided, Diaphragm::Downward);
    for _ in 0..300 {
        a.step(
            1e-3,
            &Command::Force {
                normal_force_n: 3000.0,
            },
        );
    }
    assert!(a.normal_force_n() > 2900.0);
    for _ in 0..300 {
        a.step(1e-3, &Command::Open);
    }
    assert!(a.normal_force_n() < 1.0 && a.motor_angle_rad() < 0.5);
}

/// Released (Open) after holding 3000 N, the motor rests on the open stop without
/// current: the position integral that pushed it there does not stay wound up
/// (before, the released actuator drew its 8 A limit for good, 8.6 W in the winding).
#[test]
fn an_open_actuator_draws_no_current_at_its_stop() {
    use dct_actuator::{ActuatorParams, ActuatorWithController, Command, Diaphragm, Variant};
    for v in [Variant::ForceAided, Variant::NoSpring] {
        let mut a = ActuatorWithController::new(ActuatorParams::default(), v, Diaphragm::Upward);
        for _ in 0..1000 {
            a.step(
                1e-3,
                &Command::Force {
                    normal_force_n: 3000.0,
                },
            );
        }
        assert!(a.normal_force_n() > 2900.0);
        for _ in 0..1000 {
            a.step(1e-3, &Command::Open);
        }
        assert!(
            a.motor_angle_rad() < 0.05,
            "{}: angle {}",
            v.name(),
            a.motor_angle_rad()
        );
        assert!(
            a.motor_current_a().abs() < 0.1,
            "{}: {} A at the open stop",
            v.name(),
            a.motor_current_a()
        );
    }
}
