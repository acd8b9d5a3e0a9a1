//! The paper's actuator controller (Fig. 11): clutch normal force command -> force lookup table
//! (from the diaphragm characteristic) -> motor position PID -> current PI -> PWM voltage,
//! with the current reference limited to 8 A and the voltage to the 12 V supply.

use crate::model::{Actuator, Diaphragm, Outputs, Variant};
use crate::params::ActuatorParams;
use crate::table::Table;

/// What the TCU asks of the actuator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// Release: drive to the open stop (0 rad).
    Open,
    /// Motor position command (used by the fill phase), rad.
    Position {
        /// Target motor angle, rad.
        motor_angle_rad: f64,
    },
    /// Clutch normal force command, N (through the force lookup table).
    Force {
        /// Target clutch normal force, N.
        normal_force_n: f64,
    },
}

/// The cascade controller's state (discrete, period `controller.period_s`).
#[derive(Debug, Clone)]
pub struct Controller {
    kp: f64,
    ki: f64,
    kd: f64,
    ckp: f64,
    cki: f64,
    i_max: f64,
    v_max: f64,
    t: f64,
    pos_int: f64,
    cur_int: f64,
    /// last current reference, A
    pub current_ref_a: f64,
    /// last voltage output, V
    pub voltage_v: f64,
}

impl Controller {
    /// A controller with zero integrators.
    pub fn new(p: &ActuatorParams) -> Self {
        let c = &p.controller;
        Self {
            kp: c.position_kp_a_per_rad,
            ki: c.position_ki_a_per_rad_s,
            kd: c.position_kd_a_s_per_rad,
            ckp: c.current_kp_v_per_a,
            cki: c.current_ki_v_per_a_s,
            i_max: p.supply.current_limit_a,
            v_max: p.supply.voltage_v,
            t: c.period_s,
            pos_int: 0.0,
            cur_int: 0.0,
            current_ref_a: 0.0,
            voltage_v: 0.0,
        }
    }

    /// Preset the integrators for a steady state holding `current_a` with `voltage_v`.
    pub fn preset(&mut self, current_a: f64, voltage_v: f64) {
        self.pos_int = current_a;
        self.cur_int = voltage_v;
        self.current_ref_a = current_a;
        self.voltage_v = voltage_v;
    }

    /// The bits of the controller's state (integrators and last outputs).
    fn state_bits(&self) -> [u64; 4] {
        [
            self.pos_int.to_bits(),
            self.cur_int.to_bits(),
            self.current_ref_a.to_bits(),
            self.voltage_v.to_bits(),
        ]
    }

    /// One controller period: returns the bridge voltage, V. `omega` is the measured speed.
    /// Drops the part of the position integral that pushes into the open stop: with
    /// the reference on the stop (Open) the error is zero there and the integral would
    /// otherwise keep the motor stalled against the stop at full current.
    pub fn unwind_at_open_stop(&mut self) {
        self.pos_int = self.pos_int.max(0.0);
    }

    pub fn update(&mut self, theta_ref: f64, theta: f64, omega: f64, current: f64) -> f64 {
        // position loop (PID, derivative on the measurement), output = current reference
        let e = theta_ref - theta;
        let unsat = self.kp * e + self.pos_int - self.kd * omega;
        let iref = unsat.clamp(-self.i_max, self.i_max);
        // conditional integration (anti-windup)
        if unsat == iref || unsat.signum() != e.signum() {
            self.pos_int = (self.pos_int + self.ki * e * self.t).clamp(-self.i_max, self.i_max);
        }
        // current loop (PI), output = voltage = duty * supply
        let ei = iref - current;
        let vun = self.ckp * ei + self.cur_int;
        let v = vun.clamp(-self.v_max, self.v_max);
        if vun == v || vun.signum() != ei.signum() {
            self.cur_int = (self.cur_int + self.cki * ei * self.t).clamp(-self.v_max, self.v_max);
        }
        self.current_ref_a = iref;
        self.voltage_v = v;
        v
    }
}

/// Whether two bit patterns are equal, element by element with an early exit: most periods
/// change the first (the current), and a call to `memcmp` for the whole array cost 5 % of
/// `dct-sim`'s time (perf).
#[inline]
fn same_bits<const N: usize>(a: &[u64; N], b: &[u64; N]) -> bool {
    for i in 0..N {
        if a[i] != b[i] {
            return false;
        }
    }
    true
}

/// The actuator with its controller: what the plant embeds.
#[derive(Debug, Clone)]
pub struct ActuatorWithController {
    act: Actuator,
    ctl: Controller,
    /// force lookup of the existing actuator (normal force -> motor angle)
    ex_lookup: Option<Table>,
    /// time not yet simulated (less than one controller period), s
    pending_s: f64,
    /// last motor angle reference, rad
    theta_ref: f64,
}

impl ActuatorWithController {
    /// A new actuator at rest with the clutch open, its controller reset.
    pub fn new(params: ActuatorParams, variant: Variant, diaphragm: Diaphragm) -> Self {
        let ctl = Controller::new(&params);
        let act = Actuator::new(params, variant, diaphragm);
        let ex_lookup = (variant == Variant::ExistingProduction).then(|| existing_lookup(&act));
        Self {
            act,
            ctl,
            ex_lookup,
            pending_s: 0.0,
            theta_ref: 0.0,
        }
    }

    /// Wears the clutch's linings by `wear_m` of piston travel (see
    /// [`crate::model::DiaphragmModel::wear_m`]); the force lookup follows.
    pub fn set_lining_wear_m(&mut self, wear_m: f64) {
        self.act.set_lining_wear_m(wear_m);
        if self.ex_lookup.is_some() {
            self.ex_lookup = Some(existing_lookup(&self.act));
        }
    }

    /// The mechanics.
    pub fn actuator(&self) -> &Actuator {
        &self.act
    }
    /// The mechanics, mutable (e.g. for [`Actuator::disturb_piston`]).
    pub fn actuator_mut(&mut self) -> &mut Actuator {
        &mut self.act
    }
    /// The controller.
    pub fn controller(&self) -> &Controller {
        &self.ctl
    }

    /// Set an external force on the piston, N (see [`Actuator::disturb_piston`]).
    pub fn disturb_piston(&mut self, force_n: f64) {
        self.act.disturb_piston(force_n);
    }

    /// The motor angle the force lookup table gives for a normal force, rad.
    pub fn angle_for_force(&self, normal_force_n: f64) -> f64 {
        match &self.ex_lookup {
            Some(t) => t.inverse(normal_force_n.max(0.0)),
            None => self.act.fa_angle_for_force(normal_force_n),
        }
    }

    /// The motor angle reference for a command, rad.
    pub fn reference(&self, cmd: &Command) -> f64 {
        match *cmd {
            Command::Open => 0.0,
            Command::Position { motor_angle_rad } => motor_angle_rad,
            Command::Force { normal_force_n } => self.angle_for_force(normal_force_n),
        }
    }

    /// Start at rest in equilibrium at motor angle `theta` (existing actuator: on the lever
    /// equilibrium `phi`), with the controller's integrators preset to hold it.
    pub fn set_rest(&mut self, theta: f64, phi: f64) {
        self.act.set_rest(theta, phi);
        let st = self.act.drive_state();
        self.ctl.preset(st.current, self.act.voltage_v());
        self.theta_ref = theta;
        self.pending_s = 0.0;
    }

    /// Advance by `dt_s` under `cmd`. The controller runs every `controller.period_s`; the
    /// physics uses `integration.substeps_per_period` sub-steps per period. Time that does not
    /// fill a whole period is carried to the next call, so any dt (e.g. the plant's 1 ms) works
    /// and the results do not depend on how the caller slices time.
    pub fn step(&mut self, dt_s: f64, cmd: &Command) {
        let t = self.act.params().controller.period_s;
        let subs = self.act.params().integration.substeps_per_period;
        self.theta_ref = self.reference(cmd);
        let total = self.pending_s + dt_s.max(0.0);
        let n = (total / t + 1e-9).floor();
        self.pending_s = (total - n * t).max(0.0);
        self.act.use_configured_substep();
        let open = matches!(cmd, Command::Open);
        for _ in 0..n as u64 {
            let before = self.act.dynamic_bits().map(|a| (a, self.ctl.state_bits()));
            let st = self.act.drive_state();
            if open && st.theta <= 0.0 {
                self.ctl.unwind_at_open_stop();
            }
            let u = self
                .ctl
                .update(self.theta_ref, st.theta, st.omega, st.current);
            for _ in 0..subs {
                self.act.substep(u);
            }
            // A period that left the actuator and its controller exactly as they were, bit
            // for bit, under the same reference, will do so again: the rest of this call's
            // periods are skipped, with the same result as running them (a clutch held or
            // open sits at such a fixed point for most of a drive). The energy ledger, which
            // grows every sub-step, turns this off.
            if let (Some((a0, c0)), Some(a1)) = (before, self.act.dynamic_bits()) {
                if same_bits(&a0, &a1) && same_bits(&c0, &self.ctl.state_bits()) {
                    break;
                }
            }
        }
    }

    /// Last motor angle reference, rad.
    pub fn motor_angle_ref_rad(&self) -> f64 {
        self.theta_ref
    }
    /// Motor angle, rad.
    pub fn motor_angle_rad(&self) -> f64 {
        self.act.motor_angle_rad()
    }
    /// Motor speed, rad/s.
    pub fn motor_speed_rad_s(&self) -> f64 {
        self.act.motor_speed_rad_s()
    }
    /// Armature current, A.
    pub fn motor_current_a(&self) -> f64 {
        self.act.motor_current_a()
    }
    /// Motor torque, N m.
    pub fn motor_torque_nm(&self) -> f64 {
        self.act.motor_torque_nm()
    }
    /// Electrical power, W.
    pub fn electrical_power_w(&self) -> f64 {
        self.act.electrical_power_w()
    }
    /// Clutch normal force, N.
    pub fn normal_force_n(&self) -> f64 {
        self.act.normal_force_n()
    }
    /// PWM duty cycle of the bridge, -1..1.
    pub fn pwm_duty(&self) -> f64 {
        self.ctl.voltage_v / self.act.params().supply.voltage_v
    }
    /// All outputs.
    pub fn outputs(&self) -> Outputs {
        self.act.outputs()
    }
}

/// Normal force vs motor angle of the existing actuator on its design equilibrium (upward
/// diaphragm), as the controller's lookup table.
fn existing_lookup(act: &Actuator) -> Table {
    let mut up = crate::model::DiaphragmModel::from_params(act.params(), Diaphragm::Upward);
    // The lookup follows the clutch's wear, as the force-aided one does.
    up.wear_m = act.diaphragm_model().wear_m;
    let mut xs = Vec::new();
    let mut ys: Vec<f64> = Vec::new();
    for k in 0..=100 {
        let th = 0.5 * k as f64;
        let phi = act.ex_equilibria(&up, th).first().copied().unwrap_or(0.0);
        let f = up.normal_force(phi * act.ex_arms(th).1);
        let prev = ys.last().copied().unwrap_or(0.0);
        xs.push(th);
        ys.push(f.max(prev));
    }
    // swap axes: the table maps angle -> force; we use `inverse`
    Table::new(xs, ys)
}
