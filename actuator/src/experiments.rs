//! The paper's actuator experiments as plain functions returning traces and metrics.
//!
//! **Response time** (used everywhere): the 2 % settling time, i.e. the time from the step
//! until the motor angle enters the band target +- 2 % and never leaves it again (linearly
//! interpolated between the 0.1 ms samples). We chose it over a 90 % rise time because the
//! paper's response "to follow the position step" is about arriving at the command, and a 2 %
//! band (0.72 rad, about 60 N of normal force at 3000 N) is where the clutch force is usable.

use crate::controller::{ActuatorWithController, Command};
use crate::energy::EnergyBalance;
use crate::model::Outputs;
use crate::model::{Diaphragm, Variant};
use crate::params::ActuatorParams;

/// Log interval of the traces, s (one controller period).
pub const LOG_DT_S: f64 = 1.0e-4;
/// Target of the step test, rad (paper: 36 rad <-> 3000 N).
pub const STEP_TARGET_RAD: f64 = 36.0;
/// Settling band of the response time, fraction of the target.
pub const SETTLING_BAND: f64 = 0.02;

/// One logged sample.
#[derive(Debug, Clone, Copy, Default)]
pub struct Sample {
    /// time, s
    pub t: f64,
    /// motor angle reference, rad
    pub theta_ref: f64,
    /// motor angle, rad
    pub theta: f64,
    /// motor speed, rad/s
    pub omega: f64,
    /// armature current, A
    pub current: f64,
    /// motor torque, N m
    pub torque: f64,
    /// electrical power, W
    pub power: f64,
    /// bridge voltage, V
    pub voltage: f64,
    /// piston travel, mm
    pub piston_mm: f64,
    /// diaphragm force on the piston, N
    pub piston_force: f64,
    /// clutch normal force, N
    pub normal_force: f64,
    /// normal force command (NaN if position command), N
    pub force_cmd: f64,
    /// piston disturbance, N
    pub disturbance: f64,
}

impl Sample {
    /// The sample at `t` of what the actuator outputs now.
    fn of(t: f64, theta_ref: f64, o: &Outputs, force_cmd: f64, disturbance: f64) -> Sample {
        Sample {
            t,
            theta_ref,
            theta: o.motor_angle_rad,
            omega: o.motor_speed_rad_s,
            current: o.motor_current_a,
            torque: o.motor_torque_nm,
            power: o.electrical_power_w,
            voltage: o.voltage_v,
            piston_mm: o.piston_travel_m * 1e3,
            piston_force: o.piston_force_n,
            normal_force: o.normal_force_n,
            force_cmd,
            disturbance,
        }
    }
}

/// A time series.
pub type Trace = Vec<Sample>;

/// Run `awc` for `duration_s` with a command and a piston disturbance given as functions of
/// time, logging every [`LOG_DT_S`].
pub fn run(
    awc: &mut ActuatorWithController,
    duration_s: f64,
    mut cmd: impl FnMut(f64) -> Command,
    mut dist: impl FnMut(f64) -> f64,
) -> Trace {
    let n = (duration_s / LOG_DT_S).round() as usize;
    let mut out = Vec::with_capacity(n + 1);
    for k in 0..=n {
        let t = k as f64 * LOG_DT_S;
        let c = cmd(t);
        awc.disturb_piston(dist(t));
        let force_cmd = match c {
            Command::Force { normal_force_n } => normal_force_n,
            _ => f64::NAN,
        };
        out.push(Sample::of(
            t,
            awc.reference(&c),
            &awc.outputs(),
            force_cmd,
            awc.actuator().piston_disturbance_n(),
        ));
        if k < n {
            awc.step(LOG_DT_S, &c);
        }
    }
    out
}

/// 2 % settling time of `theta` to `target` in a trace (s), `None` if it never settles.
pub fn settling_time(trace: &Trace, target: f64, band: f64) -> Option<f64> {
    let tol = band * target.abs();
    let last_out = trace.iter().rposition(|s| (s.theta - target).abs() > tol)?;
    if last_out + 1 >= trace.len() {
        return None;
    }
    let (a, b) = (trace[last_out], trace[last_out + 1]);
    // interpolate the band crossing between a (outside) and b (inside)
    let ea = (a.theta - target).abs() - tol;
    let eb = (b.theta - target).abs() - tol;
    let f = if ea - eb > 0.0 { ea / (ea - eb) } else { 1.0 };
    Some(a.t + f * (b.t - a.t))
}

/// Result of the 36 rad step test.
#[derive(Debug, Clone)]
pub struct StepResult {
    /// variant
    pub variant: Variant,
    /// diaphragm
    pub diaphragm: Diaphragm,
    /// trace (step at t = 0)
    pub trace: Trace,
    /// 2 % settling time, s
    pub response_time_s: Option<f64>,
    /// largest armature current, A
    pub peak_current_a: f64,
    /// time spent with the current reference at the limit, s
    pub time_at_limit_s: f64,
    /// normal force at the end, N
    pub final_normal_force_n: f64,
    /// energy balance over the step (see [`crate::energy`])
    pub energy: EnergyBalance,
}

/// Step of the motor position command from the open clutch to 36 rad.
pub fn step_response(p: &ActuatorParams, variant: Variant, diaphragm: Diaphragm) -> StepResult {
    let mut awc = ActuatorWithController::new(p.clone(), variant, diaphragm);
    awc.actuator_mut().track_energy(true);
    let lim = p.supply.current_limit_a;
    let mut at_limit = 0usize;
    let n = (0.5 / LOG_DT_S).round() as usize;
    let cmd = Command::Position {
        motor_angle_rad: STEP_TARGET_RAD,
    };
    let mut trace = Vec::with_capacity(n + 1);
    for k in 0..=n {
        trace.push(Sample::of(
            k as f64 * LOG_DT_S,
            STEP_TARGET_RAD,
            &awc.outputs(),
            f64::NAN,
            0.0,
        ));
        if k < n {
            awc.step(LOG_DT_S, &cmd);
            if awc.controller().current_ref_a.abs() >= lim - 1e-9 {
                at_limit += 1;
            }
        }
    }
    let response_time_s = settling_time(&trace, STEP_TARGET_RAD, SETTLING_BAND);
    let peak_current_a = trace.iter().map(|s| s.current.abs()).fold(0.0, f64::max);
    let final_normal_force_n = trace.last().map_or(0.0, |s| s.normal_force);
    StepResult {
        variant,
        diaphragm,
        trace,
        response_time_s,
        peak_current_a,
        time_at_limit_s: at_limit as f64 * LOG_DT_S,
        final_normal_force_n,
        energy: awc.actuator().energy_balance().expect("ledger on"),
    }
}

/// The normal force profile of the engagement/disengagement test (paper Figs. 17-18):
/// 0 -> 1000 -> 3000 N then back 3000 -> 1000 -> 0, ramps and plateaus. Returns N at time t.
pub fn engagement_profile(t: f64) -> f64 {
    // (time, force) corners
    const P: [(f64, f64); 10] = [
        (0.0, 0.0),
        (0.1, 0.0),
        (0.3, 1000.0),
        (0.7, 1000.0),
        (0.9, 3000.0),
        (1.3, 3000.0),
        (1.5, 1000.0),
        (1.9, 1000.0),
        (2.1, 0.0),
        (2.4, 0.0),
    ];
    for w in P.windows(2) {
        let ((t0, f0), (t1, f1)) = (w[0], w[1]);
        if t <= t1 {
            return f0 + (f1 - f0) * ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
        }
    }
    0.0
}
/// Engagement window of the profile (s): 0 -> 1000 -> 3000 N including the 3000 N plateau.
pub const ENGAGE_WINDOW: (f64, f64) = (0.1, 1.3);
/// Disengagement window (s): 3000 -> 1000 -> 0 N.
pub const DISENGAGE_WINDOW: (f64, f64) = (1.3, 2.1);
/// Plateau windows used for the "saving grows with force" check (s): 1000 N and 3000 N.
pub const PLATEAU_1000: (f64, f64) = (0.4, 0.7);
/// 3000 N plateau.
pub const PLATEAU_3000: (f64, f64) = (1.0, 1.3);

/// Run the engagement/disengagement profile.
pub fn engagement(p: &ActuatorParams, variant: Variant, diaphragm: Diaphragm) -> Trace {
    let mut awc = ActuatorWithController::new(p.clone(), variant, diaphragm);
    run(
        &mut awc,
        2.4,
        |t| Command::Force {
            normal_force_n: engagement_profile(t),
        },
        |_| 0.0,
    )
}

/// Mean |motor torque| over a window, N m.
pub fn mean_abs_torque(trace: &Trace, w: (f64, f64)) -> f64 {
    let v: Vec<f64> = trace
        .iter()
        .filter(|s| s.t >= w.0 && s.t < w.1)
        .map(|s| s.torque.abs())
        .collect();
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// Torque saving of `with` relative to `without` over a window: 1 - mean|T_with|/mean|T_without|.
pub fn torque_saving(with: &Trace, without: &Trace, w: (f64, f64)) -> f64 {
    1.0 - mean_abs_torque(with, w) / mean_abs_torque(without, w)
}

/// The figures the calibration scores, for one diaphragm: what `examples/calib` prints
/// for `tools/calibrate.py` and what `tests/holdout.rs` predicts from a held-out fit.
#[derive(Debug, Clone, Copy)]
pub struct CalibrationFigures {
    /// The 36 rad step's response time with and without the spring [ms] (`NAN` if it
    /// never settles).
    pub with_ms: f64,
    pub without_ms: f64,
    /// Motor torque saved by the spring during engagement and release [%].
    pub saving_engage_pct: f64,
    pub saving_release_pct: f64,
    /// The normal force the no-spring actuator holds at 1.25 s of the profile [N]: it
    /// must follow 3000 N.
    pub without_holds_n: f64,
    /// How long the no-spring step runs at the current limit [ms].
    pub without_at_limit_ms: f64,
    /// Mean motor torque saved on the 1000 N and the 3000 N plateaus [mN m].
    pub saved_1000_mnm: f64,
    pub saved_3000_mnm: f64,
}

impl CalibrationFigures {
    pub fn of(p: &ActuatorParams, d: Diaphragm) -> Self {
        let a = step_response(p, Variant::ForceAided, d);
        let b = step_response(p, Variant::NoSpring, d);
        let w = engagement(p, Variant::ForceAided, d);
        let wo = engagement(p, Variant::NoSpring, d);
        let saved = |window| (mean_abs_torque(&wo, window) - mean_abs_torque(&w, window)) * 1e3;
        CalibrationFigures {
            with_ms: a.response_time_s.map_or(f64::NAN, |t| t * 1e3),
            without_ms: b.response_time_s.map_or(f64::NAN, |t| t * 1e3),
            saving_engage_pct: torque_saving(&w, &wo, ENGAGE_WINDOW) * 100.0,
            saving_release_pct: torque_saving(&w, &wo, DISENGAGE_WINDOW) * 100.0,
            without_holds_n: wo
                .iter()
                .find(|s| s.t >= 1.25)
                .map_or(0.0, |s| s.normal_force),
            without_at_limit_ms: b.time_at_limit_s * 1e3,
            saved_1000_mnm: saved(PLATEAU_1000),
            saved_3000_mnm: saved(PLATEAU_3000),
        }
    }

    /// In `examples/calib`'s order.
    pub fn to_array(self) -> [f64; 8] {
        [
            self.with_ms,
            self.without_ms,
            self.saving_engage_pct,
            self.saving_release_pct,
            self.without_holds_n,
            self.without_at_limit_ms,
            self.saved_1000_mnm,
            self.saved_3000_mnm,
        ]
    }
}

/// Result of the disturbance test.
#[derive(Debug, Clone)]
pub struct DisturbanceResult {
    /// variant
    pub variant: Variant,
    /// diaphragm
    pub diaphragm: Diaphragm,
    /// trace
    pub trace: Trace,
    /// normal force of the equilibrium before the disturbance, N
    pub equilibrium_force_n: f64,
    /// normal force at the end, N
    pub final_force_n: f64,
    /// largest |normal force - equilibrium| after the disturbance ends, N
    pub max_deviation_n: f64,
    /// largest |motor angle - equilibrium| during and after the disturbance, rad
    pub max_angle_deviation_rad: f64,
    /// recovered: within 2 % of the equilibrium force for the last 0.2 s
    pub recovered: bool,
    /// growth rate of a tiny perturbation of the same equilibrium (1/s), if it grows
    pub growth_rate_per_s: Option<f64>,
    /// energy balance from the equilibrium to the end (see [`crate::energy`])
    pub energy: EnergyBalance,
}

/// Equilibrium normal force of the disturbance test, N: the normal force at the middle of the
/// steepest falling segment of the downward diaphragm's piston-force table (where a
/// negative-stiffness diaphragm is hardest to hold), used for both diaphragms and both actuators.
pub fn disturbance_equilibrium_force(p: &ActuatorParams) -> f64 {
    let t = &p.diaphragm.downward;
    let mut best = (f64::INFINITY, 0.5 * (t.travel_mm[0] + t.travel_mm[1]));
    for k in 0..t.travel_mm.len() - 1 {
        let slope =
            (t.piston_force_n[k + 1] - t.piston_force_n[k]) / (t.travel_mm[k + 1] - t.travel_mm[k]);
        if slope < best.0 {
            best = (slope, 0.5 * (t.travel_mm[k] + t.travel_mm[k + 1]));
        }
    }
    let dia = crate::model::DiaphragmModel::from_params(p, Diaphragm::Downward);
    dia.normal_force(best.1 * 1e-3)
}
/// Piston disturbance pulse: force N, start s, duration s.
pub const DISTURBANCE_PULSE: (f64, f64, f64) = (3000.0, 0.05, 0.020);
/// Duration of the disturbance test, s.
pub const DISTURBANCE_DURATION_S: f64 = 0.6;

/// Disturbance test: start at rest in the 3000 N equilibrium under the position PID, push the
/// piston with a short force pulse, watch whether the equilibrium comes back.
pub fn disturbance(
    p: &ActuatorParams,
    variant: Variant,
    diaphragm: Diaphragm,
) -> DisturbanceResult {
    let mut awc = ActuatorWithController::new(p.clone(), variant, diaphragm);
    awc.actuator_mut().track_energy(true);
    let (theta, phi) = equilibrium_for_force(&awc, disturbance_equilibrium_force(p));
    // set_rest restarts the ledger in the equilibrium
    awc.set_rest(theta, phi);
    let eq = awc.normal_force_n();
    let (fd, t0, dur) = DISTURBANCE_PULSE;
    let cmd = Command::Position {
        motor_angle_rad: theta,
    };
    let trace = run(
        &mut awc,
        DISTURBANCE_DURATION_S,
        |_| cmd,
        |t| {
            if t >= t0 && t < t0 + dur {
                fd
            } else {
                0.0
            }
        },
    );
    let after: Vec<&Sample> = trace.iter().filter(|s| s.t >= t0 + dur).collect();
    let max_dev = after
        .iter()
        .map(|s| (s.normal_force - eq).abs())
        .fold(0.0, f64::max);
    let max_angle_deviation_rad = trace
        .iter()
        .map(|s| (s.theta - theta).abs())
        .fold(0.0, f64::max);
    let tail_from = DISTURBANCE_DURATION_S - 0.2;
    let recovered = trace
        .iter()
        .filter(|s| s.t >= tail_from)
        .all(|s| (s.normal_force - eq).abs() <= 0.02 * eq);
    let final_force_n = trace.last().map_or(0.0, |s| s.normal_force);
    let energy = awc.actuator().energy_balance().expect("ledger on");
    let growth_rate_per_s = growth_rate(p, variant, diaphragm);
    DisturbanceResult {
        variant,
        diaphragm,
        trace,
        equilibrium_force_n: eq,
        final_force_n,
        max_deviation_n: max_dev,
        max_angle_deviation_rad,
        recovered,
        growth_rate_per_s,
        energy,
    }
}

/// Growth rate (1/s) of a tiny perturbation of the 3000 N equilibrium (lever angle or motor
/// angle moved by 1e-6 relative), fitted on |F - eq| between 0.01 N and 10 N, i.e. while the
/// motion is still linear; `None` if it does not grow that far within 0.3 s (a stable point).
pub fn growth_rate(p: &ActuatorParams, variant: Variant, diaphragm: Diaphragm) -> Option<f64> {
    let mut awc = ActuatorWithController::new(p.clone(), variant, diaphragm);
    let (theta, phi) = equilibrium_for_force(&awc, disturbance_equilibrium_force(p));
    awc.set_rest(theta, phi);
    let eq = awc.normal_force_n();
    match variant {
        Variant::ExistingProduction => awc.actuator_mut().set_rest(theta, phi * (1.0 + 1e-6)),
        _ => awc.actuator_mut().set_rest(theta * (1.0 + 1e-6), 0.0),
    }
    let cmd = Command::Position {
        motor_angle_rad: theta,
    };
    let trace = run(&mut awc, 0.3, |_| cmd, |_| 0.0);
    let a = trace.iter().find(|s| (s.normal_force - eq).abs() >= 0.01)?;
    let b = trace.iter().find(|s| (s.normal_force - eq).abs() >= 10.0)?;
    if b.t <= a.t {
        return None;
    }
    Some(((b.normal_force - eq).abs() / (a.normal_force - eq).abs()).ln() / (b.t - a.t))
}

/// Motor angle and lever angle of the equilibrium that gives `force` N of normal force.
/// Force-aided / no-spring: the lookup table. Existing: the roller position (bisection on the
/// motor angle) whose lever equilibrium gives that force, on the branch that passes through the
/// falling segment for the downward diaphragm (the middle root where there are three).
pub fn equilibrium_for_force(awc: &ActuatorWithController, force: f64) -> (f64, f64) {
    let act = awc.actuator();
    match act.variant() {
        Variant::ExistingProduction => {
            let dia = act.diaphragm_model();
            // the piston travel that gives `force`, then the roller position that balances it
            let s = dia.normal.inverse(force);
            let g = |th: f64| {
                let (_, oc) = act.ex_arms(th);
                act.ex_forces(dia, th, s / oc, 0.0).2
            };
            let (mut lo, mut hi) = (0.0, 60.0);
            let glo = g(lo);
            for _ in 0..80 {
                let m = 0.5 * (lo + hi);
                if g(m) * glo > 0.0 {
                    lo = m;
                } else {
                    hi = m;
                }
            }
            let th = 0.5 * (lo + hi);
            (th, s / act.ex_arms(th).1)
        }
        _ => (act.fa_angle_for_force(force), 0.0),
    }
}
