//! The actuator's mechanics: DC motor, ball screw with load-dependent efficiency, slider with
//! stick/slip Coulomb friction, the lever, the rotating assist spring and the diaphragm, for the
//! three variants. Open loop: the input is the bridge voltage.
//!
//! Integration (see README "Integration"): per sub-step h the armature current is integrated
//! exactly for a frozen speed (exponential update, so the electrical time constant never limits
//! h) and its mean over the sub-step drives the mechanics, which use semi-implicit (symplectic)
//! Euler. Stick/slip is a discrete state: a stuck drive has zero speed until the driving torque
//! exceeds the static friction; a slipping drive sticks when its speed crosses zero with a
//! driving torque inside the static band.

use crate::energy::{EnergyBalance, EnergyFlows, StoredEnergy};
use crate::params::ActuatorParams;
use crate::table::Table;

/// Which actuator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Variant {
    /// The paper's force-aided lever: fixed pivot, motor on the lever, rotating assist spring.
    ForceAided,
    /// The same mechanism without the assist spring.
    NoSpring,
    /// The paper's "existing production actuator": the motor moves the lever's roller pivot,
    /// a preloaded spring at B applies the clutch (paper appendix).
    ExistingProduction,
}

impl Variant {
    /// Short name for files and tables.
    pub fn name(self) -> &'static str {
        match self {
            Variant::ForceAided => "force-aided",
            Variant::NoSpring => "no-spring",
            Variant::ExistingProduction => "existing",
        }
    }
}

/// Which diaphragm characteristic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Diaphragm {
    /// Monotonic piston force vs travel.
    Upward,
    /// Piston force with a falling (negative-stiffness) segment.
    Downward,
}

impl Diaphragm {
    /// Short name for files and tables.
    pub fn name(self) -> &'static str {
        match self {
            Diaphragm::Upward => "upward",
            Diaphragm::Downward => "downward",
        }
    }
}

/// A diaphragm characteristic in SI units (travel in m).
#[derive(Debug, Clone)]
pub struct DiaphragmModel {
    /// Diaphragm force on the piston vs piston travel, N(m).
    pub piston: Table,
    /// Clutch normal force vs piston travel, N(m).
    pub normal: Table,
    /// Lining wear, as the extra piston travel before the plates touch [m]: 0 for a
    /// new clutch (the paper's tables). Worn linings are thinner, so the clearance
    /// grows and both characteristics start that much later; in the added gap
    /// nothing is pressed. The controller's force lookup follows it (the actuator
    /// closes force commands on its clutch's own characteristic); what wear leaves
    /// wrong is the TCU's kiss point, which its position commands aim at.
    pub wear_m: f64,
}

impl DiaphragmModel {
    /// The table of `which` from the parameters.
    pub fn from_params(p: &ActuatorParams, which: Diaphragm) -> Self {
        let t = match which {
            Diaphragm::Upward => &p.diaphragm.upward,
            Diaphragm::Downward => &p.diaphragm.downward,
        };
        let xs: Vec<f64> = t.travel_mm.iter().map(|v| v * 1e-3).collect();
        Self {
            piston: Table::new(xs.clone(), t.piston_force_n.clone()),
            normal: Table::new(xs, t.normal_force_n.clone()),
            wear_m: 0.0,
        }
    }

    /// Piston force at travel s (m); no force in the open direction past 0.
    #[inline]
    pub fn piston_force(&self, s: f64) -> f64 {
        let s = s - self.wear_m;
        if s <= 0.0 {
            0.0
        } else {
            self.piston.eval(s)
        }
    }

    /// Clutch normal force at travel s (m).
    #[inline]
    pub fn normal_force(&self, s: f64) -> f64 {
        let s = s - self.wear_m;
        if s <= 0.0 {
            0.0
        } else {
            self.normal.eval(s).max(0.0)
        }
    }

    /// Work of the piston force from travel 0 to `s` (m), J.
    pub fn piston_work(&self, s: f64) -> f64 {
        crate::energy::table_integral(&self.piston, s - self.wear_m)
    }

    /// Piston travel at which the plates press with `normal_force_n` (> 0), m.
    pub fn travel_for_force(&self, normal_force_n: f64) -> f64 {
        self.normal.inverse(normal_force_n) + self.wear_m
    }
}

/// Motor + screw + slider constants shared by all variants (derived from the parameters).
#[derive(Debug, Clone)]
pub(crate) struct Drive {
    pub r: f64,
    pub l: f64,
    pub kt: f64,
    pub j: f64,
    pub b: f64,
    /// lead / 2 pi, m/rad
    pub k_lead: f64,
    pub eta_d: f64,
    pub eta_b: f64,
    pub t_coulomb: f64,
    pub t_static: f64,
    pub v_supply: f64,
}

impl Drive {
    /// Coulomb torque capacity in direction `dir` (+1 forward) against an axial load `f` on the
    /// nut (positive opposes forward motion): fixed friction plus the screw's efficiency loss,
    /// which depends on whether the motor drives the load or the load back-drives the motor.
    #[inline]
    pub fn friction(&self, f: f64, dir: f64, fixed: f64) -> f64 {
        let ideal = (f * self.k_lead).abs();
        let loss = if f * dir > 0.0 {
            ideal * (1.0 / self.eta_d - 1.0)
        } else {
            ideal * (1.0 - self.eta_b)
        };
        fixed + loss
    }
}

/// The state of the motor shaft, with the stick/slip mode as a real state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveState {
    /// Motor angle, rad (0 = clutch open stop).
    pub theta: f64,
    /// Motor speed, rad/s.
    pub omega: f64,
    /// Armature current, A.
    pub current: f64,
    /// Stick (true) or slip (false) of the slider/screw friction.
    pub stuck: bool,
}

/// Lever state of the existing production actuator (the other variants' lever is rigidly tied
/// to the motor).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeverState {
    /// Lever angle, rad.
    pub phi: f64,
    /// Lever speed, rad/s.
    pub phi_dot: f64,
}

/// The open-loop actuator (input: bridge voltage).
#[derive(Debug, Clone)]
pub struct Actuator {
    p: ActuatorParams,
    variant: Variant,
    diaphragm: Diaphragm,
    dia: DiaphragmModel,
    pub(crate) drive: Drive,
    state: DriveState,
    lever: LeverState,
    disturbance_n: f64,
    voltage: f64,
    /// mean current over the last sub-step (drives the torque)
    current_mean: f64,
    /// existing actuator: lever profile angle vs motor angle (zero roller load at the design
    /// equilibrium with the upward diaphragm)
    profile: Option<Table>,
    /// existing actuator: roller load from the last lever sub-step, N
    ex_last_roller_force: f64,
    /// integration sub-step, s
    h: f64,
    decay: f64,
    decay_mean: f64,
    /// mean of the squared decay exp(-2 R t / L) over a sub-step (exact copper loss)
    decay_sq_mean: f64,
    /// book the energy flows (off by default: the plant does not pay for the ledger)
    track_energy: bool,
    /// energy flows since the start (construction or the last `set_rest`)
    energy: EnergyFlows,
    /// stored energy at the start of the ledger
    energy_start: StoredEnergy,
    /// The last nut load the sub-step computed and its inputs' bits (motor angle, piston
    /// disturbance, lining wear): a clutch held or open keeps its angle for thousands of
    /// sub-steps, and the lever geometry, the diaphragm table and the spring moment then
    /// give the same load, bit for bit.
    nut_memo: (u64, u64, u64, f64),
}

/// Snapshot of the outputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outputs {
    /// Motor angle, rad.
    pub motor_angle_rad: f64,
    /// Motor speed, rad/s.
    pub motor_speed_rad_s: f64,
    /// Armature current, A.
    pub motor_current_a: f64,
    /// Electromagnetic torque Kt i, N m.
    pub motor_torque_nm: f64,
    /// Electrical power into the motor u i, W.
    pub electrical_power_w: f64,
    /// Bridge voltage, V.
    pub voltage_v: f64,
    /// Piston (bearing) travel at C, m.
    pub piston_travel_m: f64,
    /// Diaphragm force on the piston (without the disturbance), N.
    pub piston_force_n: f64,
    /// Clutch normal force, N.
    pub normal_force_n: f64,
    /// Lever angle, rad.
    pub lever_angle_rad: f64,
    /// Assist (or main) spring moment on the lever, N m.
    pub spring_moment_nm: f64,
    /// Slider (nut / roller) position, m.
    pub slider_position_m: f64,
    /// Slider friction state.
    pub stuck: bool,
}

impl Actuator {
    /// A new actuator at rest with the clutch open.
    pub fn new(params: ActuatorParams, variant: Variant, diaphragm: Diaphragm) -> Self {
        let dia = DiaphragmModel::from_params(&params, diaphragm);
        let m = &params.motor;
        let lead = match variant {
            Variant::ExistingProduction => params.existing.screw_lead_m,
            _ => params.screw.lead_m,
        };
        let k_lead = lead / (2.0 * std::f64::consts::PI);
        let j = match variant {
            Variant::ExistingProduction => {
                m.inertia_kg_m2 + params.slider.mass_kg * k_lead * k_lead
            }
            _ => {
                let r = k_lead / params.lever.arm_slider_m;
                m.inertia_kg_m2
                    + params.slider.mass_kg * k_lead * k_lead
                    + params.lever.inertia_kg_m2 * r * r
            }
        };
        let drive = Drive {
            r: m.resistance_ohm,
            l: m.inductance_h,
            kt: m.torque_constant_nm_per_a,
            j,
            b: m.viscous_nm_s_per_rad,
            k_lead,
            eta_d: params.screw.efficiency_drive,
            eta_b: params.screw.efficiency_back,
            t_coulomb: m.coulomb_nm + params.slider.coulomb_n * k_lead,
            t_static: 1.2 * m.coulomb_nm + params.slider.static_n * k_lead,
            v_supply: params.supply.voltage_v,
        };
        let h = params.controller.period_s / f64::from(params.integration.substeps_per_period);
        let mut a = Self {
            p: params,
            variant,
            diaphragm,
            dia,
            drive,
            state: DriveState {
                theta: 0.0,
                omega: 0.0,
                current: 0.0,
                stuck: true,
            },
            lever: LeverState {
                phi: 0.0,
                phi_dot: 0.0,
            },
            disturbance_n: 0.0,
            voltage: 0.0,
            current_mean: 0.0,
            profile: None,
            ex_last_roller_force: 0.0,
            h,
            decay: 0.0,
            decay_mean: 0.0,
            decay_sq_mean: 0.0,
            track_energy: false,
            energy: EnergyFlows::default(),
            energy_start: StoredEnergy::default(),
            nut_memo: (u64::MAX, u64::MAX, u64::MAX, f64::NAN),
        };
        a.set_substep(h);
        if variant == Variant::ExistingProduction {
            a.profile = Some(a.existing_design_profile());
        }
        a
    }

    fn set_substep(&mut self, h: f64) {
        self.h = h;
        let ah = self.drive.r / self.drive.l * h;
        self.decay = (-ah).exp();
        self.decay_mean = (1.0 - self.decay) / ah;
        self.decay_sq_mean = (1.0 - self.decay * self.decay) / (2.0 * ah);
    }

    /// Switch the energy ledger on or off; switching it on restarts it from the present state.
    pub fn track_energy(&mut self, on: bool) {
        self.track_energy = on;
        self.reset_energy();
    }

    /// Restart the energy ledger from the present state (flows to zero, stored energy noted).
    pub fn reset_energy(&mut self) {
        self.energy = EnergyFlows::default();
        self.energy_start = self.stored_energy();
    }

    /// The energy balance since [`Actuator::track_energy`], the last [`Actuator::set_rest`] or
    /// [`Actuator::reset_energy`] (see [`crate::energy`]); `None` while the ledger is off.
    pub fn energy_balance(&self) -> Option<EnergyBalance> {
        self.track_energy.then(|| EnergyBalance {
            flows: self.energy,
            start: self.energy_start,
            end: self.stored_energy(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &ActuatorParams {
        &self.p
    }
    /// The variant.
    pub fn variant(&self) -> Variant {
        self.variant
    }
    /// The diaphragm.
    pub fn diaphragm(&self) -> Diaphragm {
        self.diaphragm
    }
    /// The diaphragm tables in SI units.
    pub fn diaphragm_model(&self) -> &DiaphragmModel {
        &self.dia
    }
    /// The integration sub-step, s.
    pub fn substep_s(&self) -> f64 {
        self.h
    }
    /// Motor shaft state.
    pub fn drive_state(&self) -> DriveState {
        self.state
    }
    /// Lever state (existing actuator; for the others it follows the motor).
    pub fn lever_state(&self) -> LeverState {
        match self.variant {
            Variant::ExistingProduction => self.lever,
            _ => LeverState {
                phi: self.fa_lever_angle(self.state.theta),
                phi_dot: self.drive.k_lead / self.p.lever.arm_slider_m * self.state.omega,
            },
        }
    }

    /// Set an external force on the piston at C (N, positive pushes the piston back towards
    /// open, i.e. adds to the diaphragm force). It stays until changed.
    pub fn disturb_piston(&mut self, force_n: f64) {
        self.disturbance_n = force_n;
    }
    /// The present piston disturbance, N.
    pub fn piston_disturbance_n(&self) -> f64 {
        self.disturbance_n
    }

    // ---------- geometry of the force-aided lever (fixed pivot) ----------

    /// Lever angle for a motor angle (force-aided and no-spring variants), rad.
    #[inline]
    pub fn fa_lever_angle(&self, theta: f64) -> f64 {
        self.drive.k_lead * theta / self.p.lever.arm_slider_m
    }

    /// Piston travel for a motor angle (force-aided and no-spring variants), m.
    #[inline]
    pub fn fa_piston_travel(&self, theta: f64) -> f64 {
        self.fa_lever_angle(theta) * self.p.lever.arm_piston_m
    }

    /// Moment of the rotating preloaded spring about O at lever angle `phi`, N m (zero when
    /// the clutch is open, growing with the angle: over-centre geometry).
    #[inline]
    pub fn assist_spring_moment(s: &crate::params::Spring, phi: f64) -> f64 {
        let (d, r) = (s.pivot_distance_m, s.arm_m);
        let (sin, cos) = phi.sin_cos();
        let l = (d * d + r * r - 2.0 * d * r * cos).sqrt();
        let force = s.preload_n - s.stiffness_n_per_m * (l - (d - r));
        force.max(0.0) * d * r * sin / l
    }

    /// Energy stored in the rotating spring at lever angle `phi` relative to the clutch open,
    /// J: minus the work of its force over the extension l - (d - r). Its derivative in phi is
    /// minus [`Actuator::assist_spring_moment`] (the same clamp at zero force), so a balance
    /// that closes shows the moment is the gradient of this potential.
    pub fn assist_spring_energy(s: &crate::params::Spring, phi: f64) -> f64 {
        let (d, r) = (s.pivot_distance_m, s.arm_m);
        let l = (d * d + r * r - 2.0 * d * r * phi.cos()).sqrt();
        -crate::energy::released_by_spring(s.preload_n, s.stiffness_n_per_m, l - (d - r))
    }

    /// [`Self::fa_nut_force`], computed again only when its inputs changed.
    #[inline]
    fn fa_nut_force_memo(&mut self, theta: f64) -> f64 {
        let key = (
            theta.to_bits(),
            self.disturbance_n.to_bits(),
            self.dia.wear_m.to_bits(),
        );
        let (a, b, c, f) = self.nut_memo;
        if (a, b, c) == key {
            return f;
        }
        let f = self.fa_nut_force(theta);
        self.nut_memo = (key.0, key.1, key.2, f);
        f
    }

    /// Axial load on the nut (N, positive opposes forward motion) for the force-aided and
    /// no-spring variants at motor angle theta, with the present disturbance.
    #[inline]
    fn fa_nut_force(&self, theta: f64) -> f64 {
        let phi = self.fa_lever_angle(theta);
        let s = phi * self.p.lever.arm_piston_m;
        let fp = self.dia.piston_force(s) + self.disturbance_n;
        let ms = if self.variant == Variant::ForceAided {
            Self::assist_spring_moment(&self.p.spring, phi)
        } else {
            0.0
        };
        (fp * self.p.lever.arm_piston_m - ms) / self.p.lever.arm_slider_m
    }

    // ---------- geometry of the existing production actuator (moving pivot) ----------

    /// Roller-to-B and roller-to-C arms at motor angle theta, m.
    #[inline]
    pub fn ex_arms(&self, theta: f64) -> (f64, f64) {
        let e = &self.p.existing;
        let ob =
            (e.arm_spring_open_m + self.drive.k_lead * theta).clamp(1e-4, 0.95 * e.lever_length_m);
        (ob, e.lever_length_m - ob)
    }

    /// Main spring force, diaphragm piston force (with disturbance) and net moment on the lever
    /// of the existing actuator, for a diaphragm model `dia`.
    #[inline]
    pub(crate) fn ex_forces(
        &self,
        dia: &DiaphragmModel,
        theta: f64,
        phi: f64,
        dist: f64,
    ) -> (f64, f64, f64) {
        let e = &self.p.existing;
        let (ob, oc) = self.ex_arms(theta);
        let fs = (e.spring_preload_n - e.spring_stiffness_n_per_m * phi * ob).max(0.0);
        let fp = dia.piston_force(phi * oc) + dist;
        (fs, fp, fs * ob - fp * oc)
    }

    /// Lever angles at which the existing actuator's lever is in static equilibrium at motor
    /// angle theta for diaphragm `dia` (all roots, ascending).
    pub fn ex_equilibria(&self, dia: &DiaphragmModel, theta: f64) -> Vec<f64> {
        let (_, oc) = self.ex_arms(theta);
        let phi_max = 4.0e-3 / oc; // 4 mm of piston travel
        let n = 800;
        let g = |phi: f64| self.ex_forces(dia, theta, phi, 0.0).2;
        let mut roots = Vec::new();
        let mut a = 0.0;
        let mut ga = g(a);
        for k in 1..=n {
            let b = phi_max * k as f64 / n as f64;
            let gb = g(b);
            if ga == 0.0 {
                roots.push(a);
            } else if ga * gb < 0.0 {
                let (mut lo, mut hi, mut glo) = (a, b, ga);
                for _ in 0..60 {
                    let m = 0.5 * (lo + hi);
                    let gm = g(m);
                    if gm * glo <= 0.0 {
                        hi = m;
                    } else {
                        lo = m;
                        glo = gm;
                    }
                }
                roots.push(0.5 * (lo + hi));
            }
            a = b;
            ga = gb;
        }
        roots
    }

    /// The lever profile angle vs motor angle: the lever curve is made so that the roller
    /// feels no axial load at the design equilibrium (upward diaphragm), as the paper's
    /// "high precision in the lever curve manufacturing" implies.
    fn existing_design_profile(&self) -> Table {
        let up = DiaphragmModel::from_params(&self.p, Diaphragm::Upward);
        let mut xs = Vec::new();
        let mut ys = Vec::new();
        for k in 0..=100 {
            let th = 0.5 * k as f64;
            let phi = self.ex_equilibria(&up, th).first().copied().unwrap_or(0.0);
            xs.push(th);
            ys.push(phi);
        }
        Table::new(xs, ys)
    }

    /// Main spring + diaphragm potential of the existing actuator at lever angle `phi` and
    /// motor angle `theta`, J (relative to the clutch open).
    fn ex_potential(&self, phi: f64, theta: f64) -> f64 {
        let e = &self.p.existing;
        let (ob, oc) = self.ex_arms(theta);
        let released = crate::energy::released_by_spring(
            e.spring_preload_n,
            e.spring_stiffness_n_per_m,
            phi * ob,
        );
        self.dia.piston_work(phi * oc) - released
    }

    /// Axial load on the roller of the existing actuator, N (positive opposes forward motion).
    #[inline]
    pub(crate) fn ex_roller_force(&self, theta: f64, phi: f64, fs: f64, fp: f64) -> f64 {
        let prof = self.profile.as_ref().map_or(0.0, |t| t.eval(theta));
        (fs + fp) * (phi - prof)
    }

    /// Axial load on the nut/roller for the present state, N.
    #[inline]
    pub(crate) fn nut_force_at(&self, theta: f64, phi: f64) -> f64 {
        match self.variant {
            Variant::ExistingProduction => {
                let (fs, fp, _) = self.ex_forces(&self.dia, theta, phi, self.disturbance_n);
                self.ex_roller_force(theta, phi, fs, fp)
            }
            _ => self.fa_nut_force(theta),
        }
    }

    /// Motor angle at which the force-aided/no-spring actuator gives `normal_force_n` (the
    /// controller's lookup table, from the diaphragm characteristic), rad.
    pub fn fa_angle_for_force(&self, normal_force_n: f64) -> f64 {
        let s = self.dia.travel_for_force(normal_force_n.max(0.0));
        self.fa_angle_for_travel(s)
    }

    fn fa_angle_for_travel(&self, s: f64) -> f64 {
        s / self.p.lever.arm_piston_m * self.p.lever.arm_slider_m / self.drive.k_lead
    }

    /// Wears the linings by `wear_m` of piston travel (see [`DiaphragmModel::wear_m`]).
    pub fn set_lining_wear_m(&mut self, wear_m: f64) {
        self.dia.wear_m = wear_m;
    }

    /// Put the actuator at rest at motor angle `theta` (and, for the existing actuator, lever
    /// angle `phi`), with the current that holds the load with an ideal screw.
    pub fn set_rest(&mut self, theta: f64, phi: f64) {
        self.lever = LeverState { phi, phi_dot: 0.0 };
        let f = self.nut_force_at(theta, phi);
        self.ex_last_roller_force = f;
        let i = f * self.drive.k_lead / self.drive.kt;
        self.state = DriveState {
            theta,
            omega: 0.0,
            current: i,
            stuck: true,
        };
        self.current_mean = i;
        self.voltage = self.drive.r * i;
        self.reset_energy();
    }

    /// Advance by `dt_s` with a constant bridge voltage `voltage_v` (clamped to the supply),
    /// using ceil(dt/h) equal sub-steps no longer than the configured sub-step h.
    pub fn step(&mut self, dt_s: f64, voltage_v: f64) {
        if dt_s <= 0.0 {
            return;
        }
        let h0 = self.p.controller.period_s / f64::from(self.p.integration.substeps_per_period);
        let n = (dt_s / h0 - 1e-9).ceil().max(1.0);
        let h = dt_s / n;
        if (h - self.h).abs() > 1e-15 {
            self.set_substep(h);
        }
        for _ in 0..n as u64 {
            self.substep(voltage_v);
        }
    }

    /// Make sure the sub-step is the configured one (after an open-loop `step` with an odd dt).
    pub(crate) fn use_configured_substep(&mut self) {
        let h0 = self.p.controller.period_s / f64::from(self.p.integration.substeps_per_period);
        if (h0 - self.h).abs() > 1e-15 {
            self.set_substep(h0);
        }
    }

    /// One integration sub-step of length h (the configured one) at voltage `u`.
    #[inline]
    pub(crate) fn substep(&mut self, u: f64) {
        let u = u.clamp(-self.drive.v_supply, self.drive.v_supply);
        self.voltage = u;
        let h = self.h;
        let st = self.state;
        // existing actuator: advance the lever first (motor angle frozen over the sub-step)
        if self.variant == Variant::ExistingProduction {
            self.lever_substeps(st.theta);
        }
        let f = match self.variant {
            Variant::ExistingProduction => self.ex_last_roller_force,
            _ => self.fa_nut_force_memo(st.theta),
        };
        let d = &self.drive;
        // electrical: exact for frozen speed
        let i_inf = (u - d.kt * st.omega) / d.r;
        let i_new = i_inf + (st.current - i_inf) * self.decay;
        let i_mean = i_inf + (st.current - i_inf) * self.decay_mean;
        let tau = d.kt * i_mean - f * d.k_lead;
        let mut omega = st.omega;
        let mut stuck = st.stuck || omega == 0.0;
        let mut stick_loss = 0.0;
        if stuck {
            let dir = tau.signum();
            let cap = d.friction(f, dir, d.t_static);
            let at_stop = st.theta <= 0.0 && tau <= 0.0;
            if tau.abs() > cap && !at_stop {
                let kin = d.friction(f, dir, d.t_coulomb);
                omega = h * (tau - dir * kin) / d.j;
                if omega * dir > 0.0 {
                    stuck = false;
                } else {
                    omega = 0.0;
                }
            } else {
                omega = 0.0;
            }
        } else {
            let dir = omega.signum();
            let kin = d.friction(f, dir, d.t_coulomb);
            let new = omega + h * (tau - d.b * omega - dir * kin) / d.j;
            if new * omega <= 0.0 {
                let tdir = tau.signum();
                if tau.abs() <= d.friction(f, tdir, d.t_static) {
                    stuck = true;
                    // static friction takes the rest of the kinetic energy
                    stick_loss = 0.5 * d.j * omega * omega;
                    omega = 0.0;
                } else {
                    omega = new;
                }
            } else {
                omega = new;
            }
        }
        self.current_mean = i_mean;
        let mut theta = st.theta + h * omega;
        let mut stop_loss = 0.0;
        if theta < 0.0 {
            theta = 0.0;
            if omega < 0.0 {
                // the open stop absorbs the impact
                stop_loss = 0.5 * d.j * omega * omega;
                omega = 0.0;
                stuck = true;
            }
        }
        if self.track_energy {
            let copper = d.r * h * self.copper_mean_sq(i_inf, st.current - i_inf);
            self.record_drive_energy(u * i_mean * h, copper, st, theta, f);
            self.energy.stick_j += stick_loss;
            self.energy.end_stop_j += stop_loss;
        }
        self.state = DriveState {
            theta,
            omega,
            current: i_new,
            stuck,
        };
    }

    /// Mean of i(t)^2 over a sub-step for i(t) = i_inf + c exp(-R t / L) (the exact solution the
    /// sub-step uses), A^2.
    #[inline]
    fn copper_mean_sq(&self, i_inf: f64, c: f64) -> f64 {
        i_inf * i_inf + 2.0 * i_inf * c * self.decay_mean + c * c * self.decay_sq_mean
    }

    /// Book the sub-step's energy flows: the source and the winding, then each force of the
    /// mechanics (as the sub-step applied it, from its start `st`) times the displacement the
    /// sub-step made, theta - st.theta. `f` is the nut load the sub-step used.
    #[inline]
    fn record_drive_energy(
        &mut self,
        source: f64,
        copper: f64,
        st: DriveState,
        theta: f64,
        f: f64,
    ) {
        let d = &self.drive;
        let dth = theta - st.theta;
        let mut e = self.energy;
        e.electrical_in_j += source;
        e.copper_j += copper;
        e.viscous_j += d.b * st.omega * dth;
        if dth != 0.0 {
            // the kinetic friction of the direction moved (the expression the sub-step used)
            let kin = d.friction(f, dth.signum(), d.t_coulomb);
            e.motor_coulomb_j += self.p.motor.coulomb_nm * dth.abs();
            e.slider_coulomb_j += (d.t_coulomb - self.p.motor.coulomb_nm) * dth.abs();
            e.screw_loss_j += (kin - d.t_coulomb) * dth.abs();
        }
        match self.variant {
            Variant::ExistingProduction => {
                e.roller_work_j += f * d.k_lead * dth;
                let phi = self.lever.phi;
                e.roller_potential_j +=
                    self.ex_potential(phi, theta) - self.ex_potential(phi, st.theta);
            }
            _ => {
                // f k_lead dtheta = (Fp + dist) ds - M dphi, split into its receivers
                let (phi0, phi1) = (self.fa_lever_angle(st.theta), self.fa_lever_angle(theta));
                let (s0, s1) = (
                    self.fa_piston_travel(st.theta),
                    self.fa_piston_travel(theta),
                );
                e.diaphragm_work_j += self.dia.piston_force(s0) * (s1 - s0);
                e.disturbance_work_j += self.disturbance_n * (s1 - s0);
                if self.variant == Variant::ForceAided {
                    let m = Self::assist_spring_moment(&self.p.spring, phi0);
                    e.assist_spring_work_j -= m * (phi1 - phi0);
                }
            }
        }
        self.energy = e;
    }

    fn lever_substeps(&mut self, theta: f64) {
        let e = &self.p.existing;
        let n = self.p.integration.existing_lever_substeps;
        let hl = self.h / f64::from(n);
        let mut lv = self.lever;
        let mut load = 0.0;
        let (ob, oc) = self.ex_arms(theta);
        let mut flows = self.energy;
        for _ in 0..n {
            let (fs, fp, m) = self.ex_forces(&self.dia, theta, lv.phi, self.disturbance_n);
            load = self.ex_roller_force(theta, lv.phi, fs, fp);
            let (phi0, damping) = (lv.phi, e.lever_damping_nm_s_per_rad * lv.phi_dot);
            lv.phi_dot += hl * (m - damping) / e.lever_inertia_kg_m2;
            lv.phi += hl * lv.phi_dot;
            if lv.phi < 0.0 {
                lv.phi = 0.0;
                flows.end_stop_j += 0.5 * e.lever_inertia_kg_m2 * lv.phi_dot.min(0.0).powi(2);
                lv.phi_dot = lv.phi_dot.max(0.0);
            }
            if !self.track_energy {
                continue;
            }
            // each lever force as applied, times the lever's rotation in this sub-step
            let dphi = lv.phi - phi0;
            flows.lever_damping_j += damping * dphi;
            flows.main_spring_work_j -= fs * ob * dphi;
            flows.diaphragm_work_j += (fp - self.disturbance_n) * oc * dphi;
            flows.disturbance_work_j += self.disturbance_n * oc * dphi;
        }
        self.energy = flows;
        self.lever = lv;
        // roller load at the lever's mean position over the step (last force evaluation)
        self.ex_last_roller_force = load;
    }

    /// Energy stored in the actuator now: every inertia's kinetic energy, the winding's
    /// magnetic energy and the springs' potential energy (springs relative to the clutch open).
    pub fn stored_energy(&self) -> StoredEnergy {
        let (p, w) = (&self.p, self.state.omega);
        let v = self.drive.k_lead * w;
        let lever = self.lever_state();
        let (lever_inertia, main_spring_j) = match self.variant {
            Variant::ExistingProduction => {
                let e = &p.existing;
                let x_b = lever.phi * self.ex_arms(self.state.theta).0;
                let released = crate::energy::released_by_spring(
                    e.spring_preload_n,
                    e.spring_stiffness_n_per_m,
                    x_b,
                );
                (e.lever_inertia_kg_m2, -released)
            }
            _ => (p.lever.inertia_kg_m2, 0.0),
        };
        StoredEnergy {
            rotor_kinetic_j: 0.5 * p.motor.inertia_kg_m2 * w * w,
            slider_kinetic_j: 0.5 * p.slider.mass_kg * v * v,
            lever_kinetic_j: 0.5 * lever_inertia * lever.phi_dot * lever.phi_dot,
            magnetic_j: 0.5 * self.drive.l * self.state.current * self.state.current,
            assist_spring_j: match self.variant {
                Variant::ForceAided => Self::assist_spring_energy(&p.spring, lever.phi),
                _ => 0.0,
            },
            main_spring_j,
            diaphragm_j: self.dia.piston_work(self.piston_travel_m()),
        }
    }

    /// Motor angle, rad.
    pub fn motor_angle_rad(&self) -> f64 {
        self.state.theta
    }
    /// Motor speed, rad/s.
    pub fn motor_speed_rad_s(&self) -> f64 {
        self.state.omega
    }
    /// Armature current, A.
    pub fn motor_current_a(&self) -> f64 {
        self.state.current
    }
    /// Electromagnetic torque, N m (from the mean current of the last sub-step).
    pub fn motor_torque_nm(&self) -> f64 {
        self.drive.kt * self.current_mean
    }
    /// Electrical power into the motor, W.
    pub fn electrical_power_w(&self) -> f64 {
        self.voltage * self.current_mean
    }
    /// The bits of everything a sub-step changes, or `None` while the energy ledger runs
    /// (it grows every sub-step). Two equal values mean the sub-steps between them left the
    /// actuator exactly where it was: see [`crate::controller::ActuatorWithController::step`].
    pub(crate) fn dynamic_bits(&self) -> Option<[u64; 9]> {
        if self.track_energy {
            return None;
        }
        let s = &self.state;
        Some([
            s.current.to_bits(),
            s.theta.to_bits(),
            s.omega.to_bits(),
            u64::from(s.stuck),
            self.voltage.to_bits(),
            self.current_mean.to_bits(),
            self.lever.phi.to_bits(),
            self.lever.phi_dot.to_bits(),
            self.ex_last_roller_force.to_bits(),
        ])
    }

    /// Bridge voltage of the last sub-step, V.
    pub fn voltage_v(&self) -> f64 {
        self.voltage
    }
    /// Piston travel at C, m.
    pub fn piston_travel_m(&self) -> f64 {
        match self.variant {
            Variant::ExistingProduction => self.lever.phi * self.ex_arms(self.state.theta).1,
            _ => self.fa_piston_travel(self.state.theta),
        }
    }
    /// Clutch normal force, N.
    pub fn normal_force_n(&self) -> f64 {
        self.dia.normal_force(self.piston_travel_m())
    }
    /// Diaphragm force on the piston (without the disturbance), N.
    pub fn piston_force_n(&self) -> f64 {
        self.dia.piston_force(self.piston_travel_m())
    }

    /// All outputs at once.
    pub fn outputs(&self) -> Outputs {
        let lever = self.lever_state();
        let spring = match self.variant {
            Variant::ForceAided => Self::assist_spring_moment(&self.p.spring, lever.phi),
            Variant::NoSpring => 0.0,
            Variant::ExistingProduction => {
                let (fs, _, _) = self.ex_forces(&self.dia, self.state.theta, lever.phi, 0.0);
                fs * self.ex_arms(self.state.theta).0
            }
        };
        Outputs {
            motor_angle_rad: self.state.theta,
            motor_speed_rad_s: self.state.omega,
            motor_current_a: self.state.current,
            motor_torque_nm: self.motor_torque_nm(),
            electrical_power_w: self.electrical_power_w(),
            voltage_v: self.voltage,
            piston_travel_m: self.piston_travel_m(),
            piston_force_n: self.piston_force_n(),
            normal_force_n: self.normal_force_n(),
            lever_angle_rad: lever.phi,
            spring_moment_nm: spring,
            slider_position_m: self.drive.k_lead * self.state.theta,
            stuck: self.state.stuck,
        }
    }
}
