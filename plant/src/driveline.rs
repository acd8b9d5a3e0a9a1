//! The paper's 4-DOF dual-clutch driveline (Liu et al. 2017, Fig. 10), behind
//! [`Driveline`].
//!
//! Four inertias carry the shift: the engine with the primary of the dual-mass flywheel
//! (DMF), the DMF secondary with the dual-clutch housing, the output (differential with
//! the reflected inertias of the output shafts and of the engaged input shafts), and the
//! wheels with the vehicle. The DMF spring-damper couples the first two, the half-shaft
//! spring-damper the last two, and the two dry clutches couple the housing to the input
//! shafts. An input shaft with no gear engaged is a body of its own (two more degrees of
//! freedom), turned by its clutch's drag and by its synchroniser.
//!
//! # Equations
//! With `r_k` the overall ratio of the gear engaged on shaft `k` (gear x final drive,
//! negative for reverse) and `T_gk` the torque shaft `k` passes to the output:
//!
//! ```text
//! J_P  w_P'  = T_e - T_dmf                          engine + DMF primary
//! J_H  w_H'  = T_dmf - T_c1 - T_c2                  DMF secondary + clutch housing
//! J_Sk w_Sk' = T_ck - c_s w_Sk - T_gk               input shafts (w_Sk = r_k w_O if engaged)
//! J_O  w_O'  = sum_k r_k T_gk - T_hs                differential + output shafts
//! J_W  w_W'  = T_hs - T_gnd - R (F_aero + F_grade)  wheels + vehicle (J_W = m R^2 + J_wheels)
//! T_dmf = k_d th_d + c_d (w_P - w_H),  th_d' = w_P - w_H
//! T_hs  = k_h th_h + c_h (w_O - w_W),  th_h' = w_O - w_W
//! T_ck  : stuck, |T_ck| <= mu_s R_eff z F_nk;  slipping, mu_k R_eff z F_nk sgn(w_H - w_Sk)
//! T_gnd : brake + rolling resistance, a Coulomb element at the wheel (holds a car at rest)
//! T_e   : pedal on the full-load / closed-throttle map, 0.2 s lag, idle governor, limit
//! ```
//!
//! An engaged shaft is folded into the output (its inertia reflected by `r_k^2`); a shaft
//! in neutral is its own body, turned by its clutch and, while it synchronises, by its
//! synchroniser cone (`T_gk`, a friction element toward the target gear's speed).
//!
//! # Numerics
//! The paper's equations are not public (model notes); this is a reconstruction from
//! physics. Every friction element (both clutches, both synchroniser cones, and the
//! wheel brake together with the rolling resistance) is a Coulomb element with real
//! stick and slip states, solved at velocity level each sub-step (Moreau / Stewart-
//! Trinkle time stepping): the impulse of each element is bounded by its capacity times
//! the step; an element stuck at the start of the sub-step stays stuck while the impulse
//! the constraint needs is within its static capacity, else it breaks away and slips
//! with its kinetic capacity; a slipping element locks when its slip would reach zero
//! within the sub-step under its kinetic capacity, from when on the static capacity
//! bounds it. The small box-constrained problem (at most 5 elements) is solved exactly
//! by an active-set method (projected Gauss-Seidel as a fallback). Two clutches closed on
//! two gears (a tie-up) are a consistent problem here: each clutch carries what the
//! constraints need, the one whose need exceeds its capacity slips, and only at a
//! standstill can both stay locked. The springs and dampers are integrated implicitly
//! (backward Euler), so the scheme is stable at any step. Its numerical damping ratio is
//! about `w h / 2`: with the default sub-step `h` = 0.25 ms, 0.009 for the DMF mode with
//! a clutch locked (68 rad/s, physical damping ratio ~0.1) and 0.025 for the fastest mode
//! (half shafts against the output with the clutches open, ~200 rad/s); the engine and
//! road-load torques are explicit (smooth, slow). `step(dt)` splits `dt` into equal
//! sub-steps no longer than that. `tests::halving_the_step_changes_the_launch_little`
//! checks convergence (1 ms / 0.25 ms against 0.5 ms / 0.125 ms).
//!
//! Sans-IO: no clock, no I/O, no randomness; the same inputs give the same outputs.
// Two clutches, two shafts, six bodies: indexing parallel arrays reads closer to the
// equations than zipped iterators.
#![allow(clippy::needless_range_loop)]

use crate::model::*;
use std::f64::consts::PI;

mod params;
pub use params::DrivelineParams;
use params::G;

const RPM: f64 = 30.0 / PI; // rad/s -> rpm

// Bodies (the velocity vector's indices).
/// Engine and DMF primary.
const P: usize = 0;
/// DMF secondary and dual-clutch housing.
const H: usize = 1;
/// Input shafts 1 (odd) and 2 (even, reverse): `S + k`.
const S: usize = 2;
/// Output: differential, output shafts, engaged input shafts reflected.
const O: usize = 4;
/// Wheels and vehicle.
const W: usize = 5;
const NB: usize = 6;
/// Friction elements: clutch 1, clutch 2, sync cone 1, sync cone 2, ground (brake and
/// rolling resistance).
const NF: usize = 5;
const GROUND: usize = 4;

/// Energy ledger since construction [J]: what went in, where it went. Exact for the
/// discrete scheme: `kinetic + potential - initial = engine + road + friction + dampers
/// - numerical - events` up to rounding (`balance_error`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EnergyLedger {
    /// Kinetic energy of all bodies now.
    pub kinetic: f64,
    /// Energy in the DMF and half-shaft springs now.
    pub potential: f64,
    /// Kinetic plus potential at construction (or at the last `set_vehicle_speed_mps`).
    pub initial: f64,
    /// Work of the engine on the crank.
    pub engine: f64,
    /// Work of aerodynamic drag and grade (negative when they take energy out).
    pub road: f64,
    /// Work of the friction elements (each negative or zero): clutch 1, clutch 2,
    /// synchroniser cones 1 and 2, ground (brake and rolling resistance).
    pub friction: [f64; 5],
    /// Work of the DMF and half-shaft dampers and the input-shaft drag (negative).
    pub dampers: f64,
    /// Energy the implicit scheme dissipates (it includes the inelastic loss when a
    /// friction element locks within a sub-step); it shrinks with the step.
    pub numerical: f64,
    /// Energy lost when a synchroniser's dog engages (the tiny residual slip).
    pub events: f64,
}

impl EnergyLedger {
    /// The balance residual [J]; zero up to rounding.
    pub fn balance_error(&self) -> f64 {
        let work = self.engine + self.road + self.friction.iter().sum::<f64>() + self.dampers
            - self.numerical
            - self.events;
        self.kinetic + self.potential - self.initial - work
    }
}

/// One synchroniser's progress toward the commanded gear.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Sync {
    /// Gear being engaged from neutral (0: none).
    target: u8,
    /// Time spent toward the neutral step or toward the engagement [s].
    timer: f64,
}

/// The 4-DOF dual-clutch driveline: engine, DMF, two dry clutches with stick/slip, two
/// input shafts with synchronisers, two final drives, half-shaft compliance, FWD
/// vehicle. See the module documentation.
#[derive(Debug, Clone)]
pub struct FourDofDriveline {
    p: DrivelineParams,
    /// Body speeds [rad/s]: P, H, S1, S2, O, W (an engaged shaft: ratio x output).
    w: [f64; NB],
    /// DMF twist (primary - secondary) and half-shaft twist (output - wheel) [rad].
    twist: [f64; 2],
    /// Lagged combustion torque demand [Nm].
    t_lag: f64,
    /// Idle governor integral [Nm].
    idle_i: f64,
    torque_limit: Option<f64>,
    engaged: [u8; 2],
    sync: [Sync; 2],
    /// Stick (0) or slip direction (+1 / -1) of each friction element after the last
    /// sub-step (clutch 1, clutch 2, cone 1, cone 2, ground).
    slip_state: [i8; NF],
    /// Whether each friction element transmitted anything in the last sub-step.
    active: [bool; NF],
    /// Friction element torques of the last sub-step [Nm] (clutches: engine into
    /// gearbox positive).
    elem_torque: [f64; NF],
    engine_torque: f64,
    throttle_actual: f64,
    energy: EnergyLedger,
    last: DrivelineState,
    /// The last sub-step's factorised system and Delassus matrix, used again while the
    /// gears, the sub-step and the friction rows are the same.
    factored: Option<Box<Factored>>,
}

impl Default for FourDofDriveline {
    fn default() -> Self {
        FourDofDriveline::new(DrivelineParams::default())
    }
}

impl FourDofDriveline {
    /// At rest, engine idling, both clutches open, both shafts in neutral.
    pub fn new(params: DrivelineParams) -> Self {
        let idle = params.idle_rpm / RPM;
        let mut d = FourDofDriveline {
            w: [idle, idle, 0.0, 0.0, 0.0, 0.0],
            twist: [0.0; 2],
            t_lag: 0.0,
            // Start in the governor's equilibrium: it holds idle against friction.
            idle_i: params.friction_nm(params.idle_rpm),
            torque_limit: params.torque_limit_nm,
            engaged: [0; 2],
            sync: [Sync::default(); 2],
            slip_state: [0; NF],
            active: [false; NF],
            elem_torque: [0.0; NF],
            engine_torque: 0.0,
            throttle_actual: 0.0,
            energy: EnergyLedger::default(),
            last: DrivelineState::default(),
            p: params,
            factored: None,
        };
        d.energy.kinetic = d.kinetic();
        d.energy.initial = d.energy.kinetic;
        d.last = d.report();
        d
    }

    pub fn params(&self) -> &DrivelineParams {
        &self.p
    }

    /// Sets (or clears) the engine torque limit [Nm] (`TCU_EngineTorqueLimit`).
    pub fn set_torque_limit(&mut self, limit_nm: Option<f64>) {
        self.torque_limit = limit_nm;
    }

    pub fn torque_limit(&self) -> Option<f64> {
        self.torque_limit
    }

    /// Puts the car at a speed [m/s] (negative: backwards) with the half shafts
    /// untwisted and the engaged shafts following; the engine and the clutch housing keep
    /// their speed. For tests and scenarios that start on the move.
    pub fn set_vehicle_speed_mps(&mut self, v_mps: f64) {
        let w = v_mps / self.p.tyre_radius_m;
        self.w[O] = w;
        self.w[W] = w;
        self.twist[1] = 0.0;
        for k in 0..2 {
            if let Some(r) = self.p.overall_ratio(self.engaged[k]) {
                self.w[S + k] = r * w;
            }
        }
        self.energy = EnergyLedger {
            kinetic: self.kinetic(),
            potential: self.potential(),
            ..EnergyLedger::default()
        };
        self.energy.initial = self.energy.kinetic + self.energy.potential;
    }

    /// Vehicle speed [m/s], signed (negative: rolling backwards).
    pub fn vehicle_speed_mps(&self) -> f64 {
        self.w[W] * self.p.tyre_radius_m
    }

    /// Torque in both half shafts together [Nm] (the `output_torque_nm` of the state).
    pub fn half_shaft_torque_nm(&self) -> f64 {
        self.p.half_shaft_stiffness * self.twist[1]
            + self.p.half_shaft_damping * (self.w[O] - self.w[W])
    }

    /// Torque in the DMF spring-damper [Nm].
    pub fn dmf_torque_nm(&self) -> f64 {
        self.p.dmf_stiffness * self.twist[0] + self.p.dmf_damping * (self.w[P] - self.w[H])
    }

    /// Speeds [rad/s], signed: engine, clutch housing, input shafts 1 and 2,
    /// differential, wheels.
    pub fn speeds_rad_s(&self) -> [f64; 6] {
        self.w
    }

    pub fn energy(&self) -> EnergyLedger {
        self.energy
    }

    fn inertia(&self) -> [f64; NB] {
        let p = &self.p;
        [
            p.primary_inertia,
            p.secondary_inertia,
            p.shaft_inertia[0],
            p.shaft_inertia[1],
            p.output_inertia(),
            p.vehicle_inertia(),
        ]
    }

    fn kinetic(&self) -> f64 {
        let j = self.inertia();
        (0..NB).map(|i| 0.5 * j[i] * self.w[i] * self.w[i]).sum()
    }

    fn potential(&self) -> f64 {
        0.5 * self.p.dmf_stiffness * self.twist[0].powi(2)
            + 0.5 * self.p.half_shaft_stiffness * self.twist[1].powi(2)
    }

    /// Valid gear for a shaft (odd: 1, 3, 5; even: 2, 4, 6, 7), else neutral.
    fn valid(k: usize, gear: u8) -> u8 {
        let ok = if k == 0 {
            matches!(gear, 1 | 3 | 5)
        } else {
            matches!(gear, 2 | 4 | 6 | 7)
        };
        if ok {
            gear
        } else {
            0
        }
    }

    /// Synchronisers: a neutral step out of the old gear, then the engagement of the new
    /// one, each timed, only while the shaft's clutch is open.
    fn update_sync(&mut self, h: f64, u: &DrivelineInputs) {
        for k in 0..2 {
            let want = Self::valid(k, u.preselect[k]);
            if want == self.engaged[k] {
                self.sync[k] = Sync::default();
                continue;
            }
            if u.normal_force_n[k] >= self.p.sync_open_force_n {
                continue; // frozen while the clutch is closed
            }
            if self.engaged[k] != 0 {
                self.sync[k].target = 0;
                self.sync[k].timer += h;
                if self.sync[k].timer >= self.p.sync_neutral_s - 1e-12 {
                    self.engaged[k] = 0;
                    self.sync[k] = Sync::default();
                }
                continue;
            }
            if self.sync[k].target != want {
                self.sync[k] = Sync {
                    target: want,
                    timer: 0.0,
                };
            }
            self.sync[k].timer += h;
            // The dog engages when the time is up and the cone has matched the speeds.
            let matched = self.active[2 + k] && self.slip_state[2 + k] == 0;
            if self.sync[k].timer >= self.p.sync_engage_s - 1e-12 && matched {
                if let Some(r) = self.p.overall_ratio(want) {
                    let before = self.kinetic();
                    self.w[S + k] = r * self.w[O];
                    self.energy.events += before - self.kinetic();
                }
                self.engaged[k] = want;
                self.sync[k] = Sync::default();
                self.slip_state[2 + k] = 0;
                self.active[2 + k] = false;
            }
        }
    }

    /// Net engine torque on the crank [Nm] and the throttle it amounts to [%].
    fn engine(&mut self, h: f64, u: &DrivelineInputs, k: &PerStep) -> (f64, f64) {
        let p = &self.p;
        let rpm = self.w[P] * RPM;
        let pedal = k.pedal;
        let full = p.full_load_nm(rpm.max(0.0));
        let fric0 = p.friction.0 + p.friction.1 * rpm.abs();
        // Pedal: 0 -> closed-throttle torque (-friction), 1 -> full load, progressive.
        let demand = k.pedal_share * (full + fric0);
        self.t_lag += (demand - self.t_lag) * (h / p.torque_lag_s).min(1.0);
        let running = rpm > p.stall_rpm;
        let mut comb = 0.0;
        // The set limit and the TCU's request (the lower of the two).
        let limit = match (self.torque_limit, u.torque_limit_nm) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        if running {
            let e = p.idle_rpm - rpm;
            self.idle_i = (self.idle_i + p.idle_ki * e * h).clamp(0.0, p.idle_max_nm);
            let gov = (p.idle_kp * e + self.idle_i).clamp(0.0, p.idle_max_nm);
            comb = self.t_lag + gov;
            if rpm > p.cutoff_rpm {
                comb = 0.0; // fuel cut
            }
            if let Some(l) = limit {
                comb = comb.min(l + fric0).max(0.0);
            }
        } else {
            self.idle_i = 0.0;
        }
        let net = comb - p.friction_nm(rpm);
        // The throttle the engine applies: the pedal, unless the limit takes it back.
        let mut throttle = 100.0 * pedal;
        if let (Some(l), true) = (limit, running) {
            throttle = throttle.min(100.0 * (l + fric0) / (full + fric0).max(1e-9));
        }
        let throttle = throttle.clamp(0.0, 100.0);
        (net, throttle)
    }

    /// One sub-step of `h` seconds.
    fn substep(&mut self, h: f64, u: &DrivelineInputs, k: &PerStep) {
        self.update_sync(h, u);
        let (t_eng, throttle) = self.engine(h, u, k);
        self.engine_torque = t_eng;
        self.throttle_actual = throttle;
        let p = &self.p;
        let j = self.inertia();
        let ratio = [
            p.overall_ratio(self.engaged[0]),
            p.overall_ratio(self.engaged[1]),
        ];
        let t = reduction(&ratio);
        let f = self.explicit_forces(p, t_eng, k);
        let springs = springs(p);
        let bb = self.body_rhs(h, &j, &f, &springs);
        let b = reduce_rhs(&t, &bb, &ratio);
        let fr = self.friction_elements(p, u, k);
        let act = self.active_rows(&fr, &t);
        let key = (self.engaged, h.to_bits());
        let fa = match self.factored.take() {
            Some(fa) if fa.fits(key, &act) => fa,
            _ => {
                let a = reduce_matrix(&t, &body_matrix(h, &j, &springs), &ratio);
                Box::new(Factored::new(key, a, &act))
            }
        };
        let del = fa.delassus(b, &act);
        let (lam, state) = self.impulses(h, &fr, &act, &del);
        let w_new = velocities(&t, &del, &lam, act.n);
        self.factored = Some(fa);
        self.account_bodies(h, t_eng, &j, &f, &springs, &w_new);
        self.account_friction(h, &fr, &act, &lam, &state, &w_new);
        self.w = w_new;
        self.energy.kinetic = self.kinetic();
        self.energy.potential = self.potential();
    }

    /// Explicit forces on the bodies [Nm]: engine, input-shaft drag, aerodynamic drag
    /// and grade (smooth and slow, so not part of the implicit system).
    fn explicit_forces(&self, p: &DrivelineParams, t_eng: f64, k: &PerStep) -> [f64; NB] {
        let mut f = [0.0; NB];
        f[P] = t_eng;
        for k in 0..2 {
            f[S + k] = -p.shaft_drag * self.w[S + k];
        }
        let v = self.w[W] * p.tyre_radius_m;
        let aero = 0.5 * p.air_density * p.cd * p.frontal_area_m2 * v * v.abs();
        let grade = p.mass_kg * G * k.sin_grade;
        f[W] = -(aero + grade) * p.tyre_radius_m;
        f
    }

    /// Body-space right-hand side with the springs and dampers integrated implicitly
    /// (backward Euler): `Ab w_new = bb` without the friction impulses ([`body_matrix`]).
    fn body_rhs(&self, h: f64, j: &[f64; NB], f: &[f64; NB], springs: &[Spring; 2]) -> [f64; NB] {
        let mut bb = [0.0; NB];
        for i in 0..NB {
            bb[i] = j[i] * self.w[i] + h * f[i];
        }
        for (s, &(a, b, k, _)) in springs.iter().enumerate() {
            bb[a] -= h * k * self.twist[s];
            bb[b] += h * k * self.twist[s];
        }
        bb
    }

    /// Friction elements: body-space rows (slip = row . w) and static and kinetic
    /// capacities [Nm] of both clutches, both synchroniser cones and the ground.
    fn friction_elements(&self, p: &DrivelineParams, u: &DrivelineInputs, k: &PerStep) -> Friction {
        let mut rows = [[0.0; NB]; NF];
        let mut cap_s = [0.0; NF];
        let mut cap_k = [0.0; NF];
        for k in 0..2 {
            rows[k][H] = 1.0;
            rows[k][S + k] = -1.0;
            cap_s[k] = p.clutch_capacity_nm(u.normal_force_n[k], true);
            cap_k[k] = p.clutch_capacity_nm(u.normal_force_n[k], false);
            // Synchroniser cone: shaft against the target gear's speed.
            let s = &self.sync[k];
            if self.engaged[k] == 0 && s.target != 0 && u.normal_force_n[k] < p.sync_open_force_n {
                if let Some(r) = p.overall_ratio(s.target) {
                    rows[2 + k][S + k] = 1.0;
                    rows[2 + k][O] = -r;
                    cap_s[2 + k] = p.sync_torque_nm;
                    cap_k[2 + k] = p.sync_torque_nm;
                }
            }
        }
        rows[GROUND][W] = 1.0;
        let brake = (u.brake_pct / 100.0).clamp(0.0, 1.0) * p.max_brake_nm;
        let rolling = p.mass_kg * G * p.rolling * k.cos_grade * p.tyre_radius_m;
        cap_s[GROUND] = brake + rolling;
        cap_k[GROUND] = brake + rolling;
        Friction { rows, cap_s, cap_k }
    }

    /// The elements with a capacity and their rows in reduced coordinates; the others
    /// are marked inactive and stuck.
    fn active_rows(&mut self, fr: &Friction, t: &[[f64; NB]; NB]) -> Active {
        let mut idx = [0usize; NF];
        let mut n = 0;
        let mut g = [[0.0; NB]; NF];
        for e in 0..NF {
            if fr.cap_k[e] <= 0.0 {
                self.active[e] = false;
                self.slip_state[e] = 0;
                continue;
            }
            idx[n] = e;
            for c in 0..NB {
                g[n][c] = (0..NB).map(|i| fr.rows[e][i] * t[i][c]).sum();
            }
            n += 1;
        }
        Active { idx, n, g }
    }

    /// The impulses of the active elements and their stick / slip states: bounded by
    /// the static capacity where the element was stuck, the kinetic one where it
    /// slipped; an element that breaks away is solved again with its kinetic capacity.
    fn impulses(
        &self,
        h: f64,
        fr: &Friction,
        act: &Active,
        del: &Delassus<'_>,
    ) -> ([f64; NF], [i8; NF]) {
        let n = act.n;
        let mut state = [0i8; NF];
        let mut beta = [0.0; NF];
        for m in 0..n {
            let e = act.idx[m];
            let stuck = self.active[e] && self.slip_state[e] == 0;
            state[m] = if self.active[e] {
                self.slip_state[e]
            } else {
                0
            };
            beta[m] = h * if stuck { fr.cap_s[e] } else { fr.cap_k[e] };
        }
        let mut lam = solve_box(del.wd, &del.c0, &beta, n, &mut state);
        // An element that broke away slips with its kinetic capacity.
        let mut again = false;
        for m in 0..n {
            let e = act.idx[m];
            let was_stuck = self.active[e] && self.slip_state[e] == 0;
            if was_stuck && state[m] != 0 && fr.cap_k[e] < fr.cap_s[e] {
                beta[m] = h * fr.cap_k[e];
                again = true;
            }
        }
        if again {
            lam = solve_box(del.wd, &del.c0, &beta, n, &mut state);
        }
        (lam, state)
    }

    /// Energy ledger of the bodies, springs and dampers (exact identities of the
    /// discrete scheme), and the new spring twists.
    fn account_bodies(
        &mut self,
        h: f64,
        t_eng: f64,
        j: &[f64; NB],
        f: &[f64; NB],
        springs: &[Spring; 2],
        w_new: &[f64; NB],
    ) {
        let en = &mut self.energy;
        en.engine += h * t_eng * w_new[P];
        en.road += h * f[W] * w_new[W];
        for k in 0..2 {
            en.dampers += h * f[S + k] * w_new[S + k];
        }
        for (s, &(ia, ib, k, c)) in springs.iter().enumerate() {
            let rate = w_new[ia] - w_new[ib];
            en.dampers -= h * c * rate * rate;
            en.numerical += 0.5 * k * (h * rate).powi(2);
            self.twist[s] += h * rate;
        }
        for i in 0..NB {
            en.numerical += 0.5 * j[i] * (w_new[i] - self.w[i]).powi(2);
        }
    }

    /// Work of the friction elements, and their state and torque for the next sub-step
    /// and the report.
    fn account_friction(
        &mut self,
        h: f64,
        fr: &Friction,
        act: &Active,
        lam: &[f64; NF],
        state: &[i8; NF],
        w_new: &[f64; NB],
    ) {
        self.elem_torque = [0.0; NF];
        self.active = [false; NF];
        for m in 0..act.n {
            let e = act.idx[m];
            let slip: f64 = (0..NB).map(|i| fr.rows[e][i] * w_new[i]).sum();
            self.energy.friction[e] += lam[m] * slip;
            self.active[e] = true;
            self.slip_state[e] = state[m];
            self.elem_torque[e] = -lam[m] / h;
        }
    }

    fn report(&self) -> DrivelineState {
        let p = &self.p;
        DrivelineState {
            engine_rpm: self.w[P] * RPM,
            engine_torque_nm: self.engine_torque,
            throttle_pct: self.throttle_actual,
            input_rpm: [self.w[S].abs() * RPM, self.w[S + 1].abs() * RPM],
            output_rpm: self.w[O].abs() * RPM,
            vehicle_kmh: self.w[W].abs() * p.tyre_radius_m * 3.6,
            output_torque_nm: self.half_shaft_torque_nm(),
            engaged: self.engaged,
            clutch_torque_nm: [self.elem_torque[0], self.elem_torque[1]],
            locked: [
                self.active[0] && self.slip_state[0] == 0,
                self.active[1] && self.slip_state[1] == 0,
            ],
        }
    }
}

impl Driveline for FourDofDriveline {
    fn step(&mut self, dt: f64, inputs: &DrivelineInputs) {
        if dt <= 0.0 || !dt.is_finite() {
            return;
        }
        let n = (dt / self.p.max_substep_s - 1e-9).ceil().max(1.0) as usize;
        let h = dt / n as f64;
        let k = PerStep::new(&self.p, inputs);
        for _ in 0..n {
            self.substep(h, inputs, &k);
        }
        self.last = self.report();
    }

    fn state(&self) -> DrivelineState {
        self.last
    }
}

/// What the inputs make of a step's sub-steps, the same in each: computed once per
/// `step` (the trigonometry and the pedal's power law cost as much as the rest of a
/// sub-step's explicit forces).
#[derive(Debug, Clone, Copy)]
struct PerStep {
    sin_grade: f64,
    cos_grade: f64,
    /// The pedal's share of the engine's torque range, `1 - (1 - pedal)^progression`.
    pedal_share: f64,
    /// The pedal, 0..1.
    pedal: f64,
}

impl PerStep {
    fn new(p: &DrivelineParams, u: &DrivelineInputs) -> Self {
        let pedal = (u.throttle_pct / 100.0).clamp(0.0, 1.0);
        let (sin_grade, cos_grade) = u.grade_rad.sin_cos();
        PerStep {
            sin_grade,
            cos_grade,
            pedal_share: 1.0 - (1.0 - pedal).powf(p.pedal_progression),
            pedal,
        }
    }
}

/// A spring-damper between two bodies: (body a, body b, stiffness, damping).
type Spring = (usize, usize, f64, f64);

/// The DMF and the half shafts.
fn springs(p: &DrivelineParams) -> [Spring; 2] {
    [
        (P, H, p.dmf_stiffness, p.dmf_damping),
        (O, W, p.half_shaft_stiffness, p.half_shaft_damping),
    ]
}

/// The friction elements of a sub-step: body-space rows (slip = row . w) and static and
/// kinetic capacities [Nm].
struct Friction {
    rows: [[f64; NB]; NF],
    cap_s: [f64; NF],
    cap_k: [f64; NF],
}

/// The active friction elements: their indices, how many, their reduced rows.
struct Active {
    idx: [usize; NF],
    n: usize,
    g: [[f64; NB]; NF],
}

/// Reduced coordinates: an engaged shaft follows the output (w_S = r q_O) and its own
/// coordinate is a dummy. t[i][c]: body i's speed per coordinate c.
fn reduction(ratio: &[Option<f64>; 2]) -> [[f64; NB]; NB] {
    let mut t = [[0.0; NB]; NB];
    for i in 0..NB {
        t[i][i] = 1.0;
    }
    for k in 0..2 {
        if let Some(r) = ratio[k] {
            t[S + k][S + k] = 0.0;
            t[S + k][O] = r;
        }
    }
    t
}

/// Body-space matrix of the sub-step's implicit system (`Ab` of [`FourDofDriveline::body_rhs`]):
/// the inertias and the springs and dampers integrated by backward Euler over `h`.
fn body_matrix(h: f64, j: &[f64; NB], springs: &[Spring; 2]) -> [[f64; NB]; NB] {
    let mut ab = [[0.0; NB]; NB];
    for i in 0..NB {
        ab[i][i] = j[i];
    }
    for &(a, b, k, c) in springs {
        let e = h * (c + h * k);
        ab[a][a] += e;
        ab[b][b] += e;
        ab[a][b] -= e;
        ab[b][a] -= e;
    }
    ab
}

/// The system matrix in reduced coordinates, `A = T' Ab T`, with the dummy coordinates of
/// the engaged shafts pinned.
fn reduce_matrix(
    t: &[[f64; NB]; NB],
    ab: &[[f64; NB]; NB],
    ratio: &[Option<f64>; 2],
) -> [[f64; NB]; NB] {
    let mut a = [[0.0; NB]; NB];
    for r in 0..NB {
        for c in 0..NB {
            let mut s = 0.0;
            for i in 0..NB {
                if t[i][r] == 0.0 {
                    continue;
                }
                for l in 0..NB {
                    s += t[i][r] * ab[i][l] * t[l][c];
                }
            }
            a[r][c] = s;
        }
    }
    for k in 0..2 {
        if ratio[k].is_some() {
            a[S + k][S + k] = 1.0; // dummy coordinate
        }
    }
    a
}

/// The right-hand side in reduced coordinates, `b = T' bb`, zero on the dummy coordinates.
fn reduce_rhs(t: &[[f64; NB]; NB], bb: &[f64; NB], ratio: &[Option<f64>; 2]) -> [f64; NB] {
    let mut b = [0.0; NB];
    for r in 0..NB {
        b[r] = (0..NB).map(|i| t[i][r] * bb[i]).sum();
    }
    for k in 0..2 {
        if ratio[k].is_some() {
            b[S + k] = 0.0;
        }
    }
    b
}

/// The factorised reduced system of a sub-step and the friction elements' responses to it
/// (`y_m = A^-1 g_m'`, `wd_ml = g_m y_l`): they depend on the gears engaged, the sub-step
/// and the active friction rows only, which stay the same for most sub-steps, so they are
/// computed again only when one of those changes (the same arithmetic: the results are
/// those of computing them every sub-step, bit for bit).
#[derive(Debug, Clone)]
struct Factored {
    key: ([u8; 2], u64),
    lu: Lu,
    n: usize,
    g: [[f64; NB]; NF],
    y: [[f64; NB]; NF],
    wd: [[f64; NF]; NF],
}

impl Factored {
    fn new(key: ([u8; 2], u64), a: [[f64; NB]; NB], act: &Active) -> Self {
        let (n, g) = (act.n, act.g);
        let lu = Lu::new(a);
        let mut y = [[0.0; NB]; NF]; // A^-1 g_j'
        for m in 0..n {
            y[m] = lu.solve(g[m]);
        }
        let mut wd = [[0.0; NF]; NF];
        for m in 0..n {
            for l in 0..n {
                wd[m][l] = dot(&g[m], &y[l]);
            }
        }
        Factored {
            key,
            lu,
            n,
            g,
            y,
            wd,
        }
    }

    /// Whether this factorisation is the one of a sub-step with `key` and `act`.
    fn fits(&self, key: ([u8; 2], u64), act: &Active) -> bool {
        let same =
            |a: &[f64; NB], b: &[f64; NB]| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
        self.key == key && self.n == act.n && (0..act.n).all(|m| same(&self.g[m], &act.g[m]))
    }

    /// The Delassus problem of the right-hand side `b`.
    fn delassus(&self, b: [f64; NB], act: &Active) -> Delassus<'_> {
        let q_free = self.lu.solve(b);
        let mut c0 = [0.0; NF];
        for m in 0..act.n {
            c0[m] = dot(&act.g[m], &q_free);
        }
        Delassus {
            q_free,
            y: &self.y,
            wd: &self.wd,
            c0,
        }
    }
}

/// The free velocities and the friction elements' Delassus problem: `q_free = A^-1 b`,
/// `y_m = A^-1 g_m'`, slips `c0 + wd lam` with `c0_m = g_m q_free`, `wd_ml = g_m y_l`.
struct Delassus<'a> {
    q_free: [f64; NB],
    /// Borrowed from the factorisation they depend on ([`Factored`]): no copy per sub-step.
    y: &'a [[f64; NB]; NF],
    wd: &'a [[f64; NF]; NF],
    c0: [f64; NF],
}

/// New body velocities: the free ones plus the friction impulses' response, mapped from
/// reduced coordinates back to the bodies.
fn velocities(t: &[[f64; NB]; NB], del: &Delassus<'_>, lam: &[f64; NF], n: usize) -> [f64; NB] {
    let mut q = del.q_free;
    for m in 0..n {
        for c in 0..NB {
            q[c] += del.y[m][c] * lam[m];
        }
    }
    let mut w_new = [0.0; NB];
    for i in 0..NB {
        w_new[i] = (0..NB).map(|c| t[i][c] * q[c]).sum();
    }
    w_new
}

fn dot(a: &[f64; NB], b: &[f64; NB]) -> f64 {
    (0..NB).map(|i| a[i] * b[i]).sum()
}

/// LU factorisation with partial pivoting of the 6 x 6 system matrix.
#[derive(Debug, Clone)]
struct Lu {
    a: [[f64; NB]; NB],
    perm: [usize; NB],
}

impl Lu {
    fn new(mut a: [[f64; NB]; NB]) -> Self {
        let mut perm = [0; NB];
        for i in 0..NB {
            perm[i] = i;
        }
        for k in 0..NB {
            let piv = (k..NB)
                .max_by(|&x, &y| a[x][k].abs().total_cmp(&a[y][k].abs()))
                .unwrap_or(k);
            a.swap(k, piv);
            perm.swap(k, piv);
            let d = a[k][k];
            for i in k + 1..NB {
                let m = a[i][k] / d;
                a[i][k] = m;
                for c in k + 1..NB {
                    a[i][c] -= m * a[k][c];
                }
            }
        }
        Lu { a, perm }
    }

    fn solve(&self, b: [f64; NB]) -> [f64; NB] {
        let mut x = [0.0; NB];
        for i in 0..NB {
            x[i] = b[self.perm[i]];
        }
        for i in 0..NB {
            for c in 0..i {
                x[i] -= self.a[i][c] * x[c];
            }
        }
        for i in (0..NB).rev() {
            for c in i + 1..NB {
                x[i] -= self.a[i][c] * x[c];
            }
            x[i] /= self.a[i][i];
        }
        x
    }
}

/// Solves the box-constrained problem of the friction elements: find impulses `lam`
/// with slips `v = c + W lam` such that each element either sticks (`v = 0`,
/// `|lam| <= beta`) or slips (`lam = -beta sign v`). `state` is the warm start and the
/// answer (0 stick, +1 / -1 slip direction). Active set, one change per iteration (the
/// worst violation); projected Gauss-Seidel as the fallback should it cycle. `W` is
/// symmetric positive definite (independent rows), so the solution exists and is unique.
fn solve_box(
    w: &[[f64; NF]; NF],
    c: &[f64; NF],
    beta: &[f64; NF],
    n: usize,
    state: &mut [i8; NF],
) -> [f64; NF] {
    let mut lam = [0.0; NF];
    for _ in 0..40 {
        // Slipping elements at their bounds; solve for the sticking ones.
        let mut sidx = [0usize; NF];
        let mut ns = 0;
        for m in 0..n {
            if state[m] == 0 {
                sidx[ns] = m;
                ns += 1;
            } else {
                lam[m] = -f64::from(state[m]) * beta[m];
            }
        }
        let mut sub = [[0.0; NF]; NF];
        let mut rhs = [0.0; NF];
        for (a, &i) in sidx[..ns].iter().enumerate() {
            rhs[a] = -c[i];
            for m in 0..n {
                if state[m] != 0 {
                    rhs[a] -= w[i][m] * lam[m];
                }
            }
            for (bb, &l) in sidx[..ns].iter().enumerate() {
                sub[a][bb] = w[i][l];
            }
        }
        let x = solve_small(sub, rhs, ns);
        for (a, &i) in sidx[..ns].iter().enumerate() {
            lam[i] = x[a];
        }
        // The worst violation, in slip-velocity units.
        let mut worst = 1e-10;
        let mut change = None;
        for m in 0..n {
            if state[m] == 0 {
                let excess = (lam[m].abs() - beta[m]) * w[m][m];
                if excess > worst {
                    worst = excess;
                    change = Some((m, if lam[m] > 0.0 { -1 } else { 1 }));
                }
            } else {
                let v = c[m] + (0..n).map(|l| w[m][l] * lam[l]).sum::<f64>();
                let wrong = -f64::from(state[m]) * v;
                if wrong > worst {
                    worst = wrong;
                    change = Some((m, 0));
                }
            }
        }
        match change {
            None => return lam,
            Some((m, s)) => state[m] = s,
        }
    }
    // Fallback: projected Gauss-Seidel from the last iterate.
    for _ in 0..2000 {
        for m in 0..n {
            let r = c[m] + (0..n).map(|l| w[m][l] * lam[l]).sum::<f64>();
            lam[m] = (lam[m] - r / w[m][m]).clamp(-beta[m], beta[m]);
        }
    }
    for m in 0..n {
        state[m] = if lam[m].abs() < beta[m] * (1.0 - 1e-9) {
            0
        } else if lam[m] > 0.0 {
            -1
        } else {
            1
        };
    }
    lam
}

/// Gaussian elimination with partial pivoting on the leading `n` x `n` block.
fn solve_small(mut a: [[f64; NF]; NF], mut b: [f64; NF], n: usize) -> [f64; NF] {
    for k in 0..n {
        let piv = (k..n)
            .max_by(|&x, &y| a[x][k].abs().total_cmp(&a[y][k].abs()))
            .unwrap_or(k);
        a.swap(k, piv);
        b.swap(k, piv);
        for i in k + 1..n {
            let m = a[i][k] / a[k][k];
            for c in k..n {
                a[i][c] -= m * a[k][c];
            }
            b[i] -= m * b[k];
        }
    }
    let mut x = [0.0; NF];
    for i in (0..n).rev() {
        let s: f64 = (i + 1..n).map(|c| a[i][c] * x[c]).sum();
        x[i] = (b[i] - s) / a[i][i];
    }
    x
}

#[cfg(test)]
mod tests;
