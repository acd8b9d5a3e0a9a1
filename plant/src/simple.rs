//! Deliberately simple models behind the plant's traits.
//!
//! They exist so that the TCU, the bus and the tools can be built and tested end to
//! end before the real physics lands: the force-aided lever actuator (DC motor, ball
//! screw, lever, assist spring, diaphragm) and the 4-DOF driveline (dual-mass flywheel,
//! half-shaft compliance) replace them behind the same traits. What they keep right:
//! signs, units, a clearance then a stiffness in the actuator, clutches that really
//! lock and slip, gear ratios, road load.
// Two clutches, two shafts: indexing parallel arrays by clutch number reads closer to
// the equations than zipped iterators.
#![allow(clippy::needless_range_loop)]
use crate::model::*;
use dct_vehicle::{ActuatorKind, Vehicle};
use std::f64::consts::PI;

const RPM: f64 = 30.0 / PI; // rad/s -> rpm
const G: f64 = 9.81; // m/s^2

/// Parameters of [`SimpleActuator`]. Values: unit, reason.
#[derive(Debug, Clone)]
pub struct SimpleActuatorParams {
    /// Motor angle at which the plates touch [rad]: the vehicle profile's simple actuator; the real actuator's
    /// clearance phase takes the same role.
    pub kiss_angle_rad: f64,
    /// Normal force per radian of motor angle past the kiss point [N/rad]: set so that
    /// 36 rad gives 3000 N, the paper's calibration point: 3000 / (36 - kiss).
    pub stiffness_n_per_rad: f64,
    /// Position loop time constant [s]: the paper's 36 rad step takes ~160 ms, so
    /// 160 ms is about four time constants plus the speed limit.
    pub time_constant_s: f64,
    /// Motor speed limit [rad/s]: a 12 V motor of this size runs ~600 rad/s unloaded.
    pub max_speed_rad_s: f64,
    /// Motor torque per newton of normal force [Nm/N], through screw and lever:
    /// 3000 N needs 0.18 Nm (6 A at 0.03 Nm/A), in the model notes' sanity check range.
    pub torque_per_newton: f64,
    /// Motor torque constant [Nm/A] (model notes' sanity check).
    pub kt: f64,
    /// Rotor plus screw inertia reflected to the motor [kg m^2]: small-motor order.
    pub inertia: f64,
    /// Current limit [A] (the paper's 8 A).
    pub max_current_a: f64,
    /// Armature circuit resistance [ohm]: dct-actuator's calibrated 50 W motor
    /// (actuator/config/actuator.toml), for the electrical power u i = R i^2 + kt i w.
    pub resistance_ohm: f64,
}

impl Default for SimpleActuatorParams {
    /// The built-in vehicle's.
    fn default() -> Self {
        SimpleActuatorParams::for_vehicle(&Vehicle::builtin())
    }
}

impl SimpleActuatorParams {
    /// The first-order actuator of `vehicle`: its kiss point from the profile.
    pub fn for_vehicle(vehicle: &Vehicle) -> Self {
        let kiss = vehicle.actuator(ActuatorKind::Simple).kiss_angle_rad;
        SimpleActuatorParams {
            kiss_angle_rad: kiss,
            stiffness_n_per_rad: 3000.0 / (36.0 - kiss),
            time_constant_s: 0.025,
            max_speed_rad_s: 600.0,
            torque_per_newton: 6.0e-5,
            kt: 0.03,
            inertia: 2.0e-5,
            max_current_a: 8.0,
            resistance_ohm: 0.1349,
        }
    }
}

/// A position servo with a rate limit over a clearance-then-linear spring.
#[derive(Debug, Clone, Default)]
pub struct SimpleActuator {
    p: SimpleActuatorParams,
    state: ActuatorState,
}

impl SimpleActuator {
    pub fn new(p: SimpleActuatorParams) -> Self {
        SimpleActuator {
            p,
            state: ActuatorState::default(),
        }
    }

    fn force_at(&self, angle: f64) -> f64 {
        ((angle - self.p.kiss_angle_rad) * self.p.stiffness_n_per_rad).max(0.0)
    }

    /// The force lookup of the controller: motor angle for a normal force.
    fn angle_for(&self, force: f64) -> f64 {
        if force <= 0.0 {
            // Stay just short of the kiss point, ready for the next engagement.
            self.p.kiss_angle_rad - 0.5
        } else {
            self.p.kiss_angle_rad + force / self.p.stiffness_n_per_rad
        }
    }
}

impl ClutchActuator for SimpleActuator {
    fn step(&mut self, dt: f64, cmd: ActuatorCommand) {
        let target = match cmd {
            ActuatorCommand::Open => 0.0,
            ActuatorCommand::Position(a) => a,
            ActuatorCommand::Force(f) => self.angle_for(f),
        };
        let s = self.state;
        let speed = ((target - s.motor_angle_rad) / self.p.time_constant_s)
            .clamp(-self.p.max_speed_rad_s, self.p.max_speed_rad_s);
        let accel = (speed - s.motor_speed_rad_s) / dt;
        let angle = s.motor_angle_rad + speed * dt;
        let force = self.force_at(angle);
        let torque = force * self.p.torque_per_newton + self.p.inertia * accel;
        let current = (torque / self.p.kt).clamp(-self.p.max_current_a, self.p.max_current_a);
        self.state = ActuatorState {
            motor_angle_rad: angle,
            motor_speed_rad_s: speed,
            motor_current_a: current,
            normal_force_n: force,
            electrical_power_w: self.p.resistance_ohm * current * current
                + self.p.kt * current * speed,
        };
    }

    fn state(&self) -> ActuatorState {
        self.state
    }
}

/// Parameters of [`SimpleDriveline`]. Values: unit, source.
#[derive(Debug, Clone)]
pub struct SimpleDrivelineParams {
    /// Engine + primary flywheel inertia [kg m^2] (Simscape DCT example: 0.2).
    pub engine_inertia: f64,
    /// Full-load torque curve [(rpm, Nm)]: 250 Nm plateau (6DCT250 input limit), 100 kW
    /// at 5500 rpm, 7000 rpm redline (Simscape DCT example).
    pub full_load: [(f64, f64); 6],
    /// Engine friction torque [Nm] = c0 + c1 * rpm: typical small petrol engine.
    pub friction: (f64, f64),
    /// Idle speed [rpm] and its governor gain [Nm/rpm] (Simscape: 800 rpm idle).
    pub idle_rpm: f64,
    pub idle_gain: f64,
    /// Torque build-up lag [s] (Simscape DCT example: 0.2 s).
    pub torque_lag_s: f64,
    /// Gear ratios 1..6 and reverse: the vehicle profile's gearbox.
    pub ratios: [f64; 7],
    /// Final drive of each gear 1..6 and reverse: the vehicle profile's.
    pub final_drive: [f64; 7],
    /// Input shaft inertias, odd and even [kg m^2] (Simscape DCT example).
    pub shaft_inertia: [f64; 2],
    /// Clutch friction, kinetic and static: the vehicle profile's clutch.
    pub mu_kinetic: f64,
    pub mu_static: f64,
    /// Clutch effective radius [m] and friction surfaces: the vehicle profile's clutch.
    pub clutch_radius_m: f64,
    pub clutch_surfaces: f64,
    /// Synchroniser time to engage a gear on an open shaft [s]: typical DCT 0.1-0.3 s.
    pub sync_time_s: f64,
    /// Vehicle mass [kg], tyre radius [m], wheel inertia total [kg m^2] (Simscape example:
    /// 1600 kg, 0.312 m, 4 x 0.5).
    pub mass_kg: f64,
    pub tyre_radius_m: f64,
    pub wheel_inertia: f64,
    /// Drag coefficient and frontal area [m^2] (Simscape example: 0.4, 3).
    pub cd: f64,
    pub frontal_area_m2: f64,
    /// Rolling resistance coefficient: passenger-car tyre on asphalt, 0.012.
    pub rolling: f64,
    /// Air density [kg/m^3] at 20 degC.
    pub air_density: f64,
    /// Brake torque at the wheels for a full pedal [Nm]: 0.8 g on 1600 kg at 0.312 m.
    pub max_brake_nm: f64,
}

impl Default for SimpleDrivelineParams {
    /// The built-in vehicle's.
    fn default() -> Self {
        SimpleDrivelineParams::for_vehicle(&Vehicle::builtin())
    }
}

impl SimpleDrivelineParams {
    /// The rigid driveline of `vehicle`: its gearbox and clutches from the profile.
    pub fn for_vehicle(vehicle: &Vehicle) -> Self {
        let c = &vehicle.clutch;
        SimpleDrivelineParams {
            engine_inertia: 0.2,
            full_load: [
                (0.0, 100.0),
                (1000.0, 160.0),
                (2000.0, 240.0),
                (4500.0, 250.0),
                (5500.0, 174.0),
                (7000.0, 120.0),
            ],
            friction: (8.0, 0.003),
            idle_rpm: 800.0,
            idle_gain: 0.5,
            torque_lag_s: 0.2,
            ratios: vehicle.gearbox.ratios,
            final_drive: vehicle.final_drive_per_gear(),
            shaft_inertia: [0.0023, 0.0009],
            mu_kinetic: c.mu_kinetic,
            mu_static: c.mu_static,
            clutch_radius_m: c.radius_m,
            clutch_surfaces: c.surfaces,
            sync_time_s: 0.15,
            mass_kg: 1600.0,
            tyre_radius_m: 0.312,
            wheel_inertia: 2.0,
            cd: 0.4,
            frontal_area_m2: 3.0,
            rolling: 0.012,
            air_density: 1.2,
            max_brake_nm: 0.8 * 1600.0 * G * 0.312,
        }
    }
}

/// Engine, two clutches, two input shafts with synchronisers, rigid output, vehicle.
#[derive(Debug, Clone)]
pub struct SimpleDriveline {
    p: SimpleDrivelineParams,
    w_engine: f64,
    w_wheel: f64,
    /// Speed of each input shaft while no gear is engaged on it [rad/s].
    w_free: [f64; 2],
    engaged: [u8; 2],
    sync: [(u8, f64); 2],
    engine_torque: f64,
    locked: [bool; 2],
    last: DrivelineState,
}

impl SimpleDriveline {
    pub fn new(p: SimpleDrivelineParams) -> Self {
        let w = p.idle_rpm / RPM;
        SimpleDriveline {
            p,
            w_engine: w,
            w_wheel: 0.0,
            w_free: [0.0; 2],
            engaged: [0; 2],
            sync: [(0, 0.0); 2],
            engine_torque: 0.0,
            locked: [false; 2],
            last: DrivelineState::default(),
        }
    }

    pub fn params(&self) -> &SimpleDrivelineParams {
        &self.p
    }

    fn ratio(&self, gear: u8) -> Option<f64> {
        let i = match gear {
            1..=6 => usize::from(gear - 1),
            7 => 6,
            _ => return None,
        };
        // Reverse turns the output backwards.
        let sign = if gear == 7 { -1.0 } else { 1.0 };
        Some(sign * self.p.ratios[i] * self.p.final_drive[i])
    }

    fn full_load(&self, rpm: f64) -> f64 {
        let t = &self.p.full_load;
        if rpm <= t[0].0 {
            return t[0].1;
        }
        for w in t.windows(2) {
            if rpm <= w[1].0 {
                let a = (rpm - w[0].0) / (w[1].0 - w[0].0);
                return w[0].1 + a * (w[1].1 - w[0].1);
            }
        }
        0.0 // past the last point: fuel cut
    }

    fn shaft_speed(&self, k: usize) -> f64 {
        match self.ratio(self.engaged[k]) {
            Some(r) => r * self.w_wheel,
            None => self.w_free[k],
        }
    }
}

impl SimpleDriveline {
    /// Synchronisers: a gear changes only on a shaft whose clutch is open.
    fn update_sync(&mut self, dt: f64, u: &DrivelineInputs) {
        for k in 0..2 {
            let want = u.preselect[k];
            if want == self.engaged[k] {
                self.sync[k] = (want, 0.0);
                continue;
            }
            if u.normal_force_n[k] > 50.0 {
                continue;
            }
            if self.sync[k].0 != want {
                self.sync[k] = (want, 0.0);
            }
            self.sync[k].1 += dt;
            if self.sync[k].1 >= self.p.sync_time_s {
                self.engaged[k] = want;
                self.locked[k] = false;
            }
        }
    }

    /// Net engine torque on the crank [Nm]: pedal on the full-load curve, idle
    /// governor, friction, lag, and the TCU's limit.
    fn engine(&mut self, dt: f64, u: &DrivelineInputs) -> f64 {
        let p = &self.p;
        let rpm = self.w_engine * RPM;
        let idle = (p.idle_gain * (p.idle_rpm - rpm)).clamp(0.0, 60.0);
        let demand = if rpm < 7200.0 {
            (u.throttle_pct / 100.0).clamp(0.0, 1.0) * self.full_load(rpm) + idle
        } else {
            0.0
        };
        self.engine_torque += (demand - self.engine_torque) * (dt / p.torque_lag_s).min(1.0);
        let running = rpm > 300.0;
        let friction = p.friction.0 + p.friction.1 * rpm;
        if running {
            // The TCU's limit acts on the combustion torque (ignition retard, instant).
            let comb = u.torque_limit_nm.map_or(self.engine_torque, |l| {
                self.engine_torque.min(l + friction).max(0.0)
            });
            comb - friction
        } else {
            0.0
        }
    }

    /// Clutch capacity [Nm] for a normal force [N] and a friction coefficient.
    fn cap(&self, f: f64, mu: f64) -> f64 {
        let p = &self.p;
        mu * p.clutch_radius_m * p.clutch_surfaces * f.max(0.0)
    }

    /// Road load at the wheels (rolling resistance, aerodynamic drag, grade), the brake
    /// torque, and the vehicle's inertia at the wheels.
    fn road_load(&self, u: &DrivelineInputs) -> RoadLoad {
        let p = &self.p;
        let v = self.w_wheel * p.tyre_radius_m;
        let grade = u.grade_rad;
        let resist = p.tyre_radius_m
            * (p.mass_kg
                * G
                * p.rolling
                * grade.cos()
                * v.signum()
                * (v.abs() > 0.01) as u8 as f64
                + 0.5 * p.air_density * p.cd * p.frontal_area_m2 * v * v.abs())
            + p.tyre_radius_m * p.mass_kg * G * grade.sin();
        let brake = (u.brake_pct / 100.0).clamp(0.0, 1.0) * p.max_brake_nm;
        let j_vehicle = p.mass_kg * p.tyre_radius_m.powi(2) + p.wheel_inertia;
        RoadLoad {
            resist,
            brake,
            j_vehicle,
        }
    }

    /// Engine and wheel accelerations with no clutch locked to an engaged gear.
    fn free_accelerations(
        &self,
        t_engine: f64,
        torque: &[f64; 2],
        ratios: &[Option<f64>; 2],
        load: &RoadLoad,
    ) -> (f64, f64) {
        let w_engine_dot = (t_engine - torque[0] - torque[1]) / self.p.engine_inertia;
        let w_wheel_dot = (ratios[0].map_or(0.0, |r| r * torque[0])
            + ratios[1].map_or(0.0, |r| r * torque[1])
            - load.resist
            - load.brake * self.w_wheel.signum())
            / load.j_vehicle;
        (w_engine_dot, w_wheel_dot)
    }

    /// Clutch torques and accelerations: slipping clutches from their kinetic capacity;
    /// a locked one carries what the constraint needs, unless that exceeds its static
    /// capacity (then it breaks away).
    fn dynamics(
        &mut self,
        t_engine: f64,
        u: &DrivelineInputs,
        ratios: &[Option<f64>; 2],
        load: &RoadLoad,
    ) -> Dynamics {
        let mut torque = [0.0f64; 2];
        for k in 0..2 {
            let slip = self.w_engine - self.shaft_speed(k);
            torque[k] = if self.locked[k] {
                0.0
            } else {
                self.cap(u.normal_force_n[k], self.p.mu_kinetic) * (slip / 0.5).clamp(-1.0, 1.0)
            };
        }
        // At most one clutch can be locked to an engaged gear (two would be a tie-up the
        // rigid model cannot represent: the weaker one slips).
        let lock_k = (0..2).find(|&k| self.locked[k] && ratios[k].is_some());
        let w_wheel_dot;
        let w_engine_dot;
        if let (Some(k), Some(r)) = (lock_k, lock_k.and_then(|k| ratios[k])) {
            let p = &self.p;
            let j = 1 - k;
            let other_to_wheel = ratios[j].map_or(0.0, |rj| rj * torque[j]);
            let j_tot = load.j_vehicle + p.engine_inertia * r * r + p.shaft_inertia[k] * r * r;
            let drive = r * (t_engine - torque[j]) + other_to_wheel;
            let locked_dot = (drive - load.resist - load.brake * self.w_wheel.signum()) / j_tot;
            let needed = t_engine - torque[j] - p.engine_inertia * r * locked_dot;
            if needed.abs() > self.cap(u.normal_force_n[k], p.mu_static) {
                self.locked[k] = false;
                torque[k] = self.cap(u.normal_force_n[k], self.p.mu_kinetic) * needed.signum();
                (w_engine_dot, w_wheel_dot) =
                    self.free_accelerations(t_engine, &torque, ratios, load);
            } else {
                torque[k] = needed;
                w_wheel_dot = locked_dot;
                w_engine_dot = r * w_wheel_dot;
            }
        } else {
            (w_engine_dot, w_wheel_dot) = self.free_accelerations(t_engine, &torque, ratios, load);
        }
        Dynamics {
            torque,
            lock_k,
            w_engine_dot,
            w_wheel_dot,
        }
    }

    /// Brakes hold a stopped car while they can.
    fn brake_hold(&self, dt: f64, load: &RoadLoad, dy: &mut Dynamics) {
        if self.w_wheel.abs() < 0.05 && load.brake > 0.0 {
            let drive = load.j_vehicle * dy.w_wheel_dot + load.brake * self.w_wheel.signum();
            if drive.abs() <= load.brake {
                dy.w_wheel_dot = -self.w_wheel / dt;
                if dy.lock_k.is_some() {
                    dy.w_engine_dot = 0.0;
                }
            }
        }
    }

    /// Integrate the speeds (semi-implicit Euler): engine, wheels, free shafts (which
    /// follow their clutch, with a little drag); a locked clutch ties the engine on.
    fn integrate(&mut self, dt: f64, ratios: &[Option<f64>; 2], dy: &Dynamics) {
        let torque = &dy.torque;
        self.w_wheel += dy.w_wheel_dot * dt;
        self.w_engine = (self.w_engine + dy.w_engine_dot * dt).max(0.0);
        for k in 0..2 {
            if ratios[k].is_none() {
                // A free shaft follows its clutch, with a little drag.
                let drag = 0.5 * self.w_free[k].signum();
                self.w_free[k] += (torque[k] - drag) / self.p.shaft_inertia[k] * dt;
                if self.w_free[k].abs() < 0.5 && torque[k].abs() < 0.5 {
                    self.w_free[k] = 0.0;
                }
            } else {
                self.w_free[k] = self.shaft_speed(k);
            }
        }
        if let Some(k) = dy.lock_k {
            if let Some(r) = ratios[k] {
                self.w_engine = r * self.w_wheel;
            }
        }
    }

    /// Clutches that lock: a slipping clutch on an engaged gear whose slip crossed zero
    /// (at most one per step, with a momentum-conserving lock-up); an open clutch
    /// unlocks.
    fn lock_up(
        &mut self,
        u: &DrivelineInputs,
        ratios: &[Option<f64>; 2],
        lock_k: Option<usize>,
        slip_before: [f64; 2],
        j_vehicle: f64,
    ) {
        for k in 0..2 {
            if self.locked[k] || ratios[k].is_none() || lock_k.is_some() {
                continue;
            }
            let slip = self.w_engine - self.shaft_speed(k);
            let crossed = slip.signum() != slip_before[k].signum() || slip.abs() < 0.2;
            if crossed && self.cap(u.normal_force_n[k], self.p.mu_static) > 1.0 {
                self.locked[k] = true;
                if let Some(r) = ratios[k] {
                    // Momentum-conserving lock-up of engine and vehicle.
                    let jv = j_vehicle;
                    let je = self.p.engine_inertia * r * r;
                    self.w_wheel = (jv * self.w_wheel + je * self.w_engine / r) / (jv + je);
                    self.w_engine = r * self.w_wheel;
                }
                break;
            }
        }
        for k in 0..2 {
            if u.normal_force_n[k] <= 0.0 {
                self.locked[k] = false;
            }
        }
    }
}

/// Road load at the wheels [Nm], full brake torque available [Nm], vehicle inertia at
/// the wheels [kg m^2].
struct RoadLoad {
    resist: f64,
    brake: f64,
    j_vehicle: f64,
}

/// Clutch torques [Nm], the clutch locked to an engaged gear (if any), and the engine
/// and wheel accelerations [rad/s^2].
struct Dynamics {
    torque: [f64; 2],
    lock_k: Option<usize>,
    w_engine_dot: f64,
    w_wheel_dot: f64,
}

impl Driveline for SimpleDriveline {
    fn step(&mut self, dt: f64, u: &DrivelineInputs) {
        self.update_sync(dt, u);
        let t_engine = self.engine(dt, u);
        let load = self.road_load(u);
        let ratios = [self.ratio(self.engaged[0]), self.ratio(self.engaged[1])];
        let mut dy = self.dynamics(t_engine, u, &ratios, &load);
        self.brake_hold(dt, &load, &mut dy);
        let out_torque =
            load.j_vehicle * dy.w_wheel_dot + load.resist + load.brake * self.w_wheel.signum();

        // Integrate, then look for clutches that lock.
        let slip_before = [
            self.w_engine - self.shaft_speed(0),
            self.w_engine - self.shaft_speed(1),
        ];
        self.integrate(dt, &ratios, &dy);
        self.lock_up(u, &ratios, dy.lock_k, slip_before, load.j_vehicle);

        self.last = DrivelineState {
            engine_rpm: self.w_engine * RPM,
            engine_torque_nm: t_engine,
            throttle_pct: u.throttle_pct,
            input_rpm: [
                self.shaft_speed(0).abs() * RPM,
                self.shaft_speed(1).abs() * RPM,
            ],
            output_rpm: self.w_wheel.abs() * RPM,
            vehicle_kmh: self.w_wheel.abs() * self.p.tyre_radius_m * 3.6,
            output_torque_nm: out_torque,
            engaged: self.engaged,
            clutch_torque_nm: dy.torque,
            locked: self.locked,
        };
    }

    fn state(&self) -> DrivelineState {
        self.last
    }
}
