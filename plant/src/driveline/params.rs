//! The parameters of the 4-DOF driveline ([`super::FourDofDriveline`]): the one place
//! they are set, each with its value, unit and source or reasoning. The model notes
//! (`docs/model-notes.md`) give the public values; the DMF, half-shaft,
//! synchroniser and governor values are not public and are chosen from typical
//! literature ranges, as each field says.

use dct_vehicle::Vehicle;

/// Gravity [m/s^2].
pub(super) const G: f64 = 9.81;

/// Parameters of [`super::FourDofDriveline`]: the one place they are set. Each field: value,
/// unit, source or reasoning.
#[derive(Debug, Clone, PartialEq)]
pub struct DrivelineParams {
    // --- Engine ---
    /// Engine (crank train) plus DMF primary inertia: 0.13 kg m^2. The Simscape DCT
    /// example lumps engine and flywheel at 0.2 kg m^2; split with the DMF secondary
    /// below (0.13 + 0.07 = 0.2) in the usual DMF proportion (primary heavier).
    pub primary_inertia: f64,
    /// Full-load torque curve [(rpm, Nm)] at the crank: 250 Nm plateau (6DCT250 input
    /// rating), 100 kW at 5500 rpm (174 Nm), 7000 rpm maximum (Simscape DCT example);
    /// linear in between.
    pub full_load: [(f64, f64); 6],
    /// Friction and pumping (closed-throttle motoring) torque [Nm] = c0 + c1 * rpm:
    /// 10 Nm + 0.005 Nm/rpm, i.e. 14 Nm at idle and 40 Nm at 6000 rpm, a motoring FMEP
    /// of about 0.9 to 2.5 bar on a 2 l engine (textbook range, Heywood ch. 13).
    pub friction: (f64, f64),
    /// Idle speed: 800 rpm (Simscape DCT example).
    pub idle_rpm: f64,
    /// Idle governor proportional gain: 0.3 Nm/rpm. It acts through the fast
    /// (spark-advance) path, without the torque lag; with the integral gain below the
    /// free engine's idle loop is critically damped (Ki = Kp^2 / 4J in rad/s units).
    pub idle_kp: f64,
    /// Idle governor integral gain: 1.0 Nm/(rpm s) (see `idle_kp`).
    pub idle_ki: f64,
    /// Idle governor authority: 60 Nm (chosen: enough to hold idle against a dragging
    /// clutch at creep, a quarter of the full load).
    pub idle_max_nm: f64,
    /// First-order lag of the combustion torque behind the pedal: 0.2 s (Simscape DCT
    /// example).
    pub torque_lag_s: f64,
    /// Pedal progression n: the torque demand is the fraction 1 - (1 - pedal)^n of the
    /// range from closed throttle to full load. 2 (chosen): drive-by-wire pedal maps are
    /// progressive in normal modes, and 25 % pedal then asks for 44 % of the range; with
    /// n = 1 (linear) 25 % pedal nets under 45 Nm above 2000 rpm, too little to
    /// reach 100 km/h, which any car with this 100 kW engine does at a quarter pedal.
    pub pedal_progression: f64,
    /// Fuel cut above 7000 rpm (Simscape DCT example: 7000 rpm maximum).
    pub cutoff_rpm: f64,
    /// Below 300 rpm the engine does not fire (stalled; only its friction acts). Chosen:
    /// a starter cranks at ~200-300 rpm.
    pub stall_rpm: f64,
    /// Engine torque limit [Nm] on the net crank torque (`TCU_EngineTorqueLimit`), by
    /// ignition retard (instantaneous, no lag); `None`: no limit. The closed-throttle
    /// torque is the floor. Default `None`; change it at run time with
    /// [`super::FourDofDriveline::set_torque_limit`].
    pub torque_limit_nm: Option<f64>,

    // --- Dual-mass flywheel ---
    /// DMF secondary plus dual-clutch housing (pressure plates, centre plate) inertia:
    /// 0.07 kg m^2 (see `primary_inertia`).
    pub secondary_inertia: f64,
    /// DMF arc-spring stiffness: 600 Nm/rad (10.5 Nm/deg). Not public: typical main stage
    /// 5-20 Nm/deg in the literature; this value puts the DMF resonance with a locked
    /// clutch at sqrt(600 / 0.13) = 68 rad/s (11 Hz, the 2nd order of 325 rpm on a
    /// 4-cylinder), well below idle as DMFs are designed.
    pub dmf_stiffness: f64,
    /// DMF damping: 2 Nm s/rad, a damping ratio of ~0.1 at that resonance (arc-spring
    /// friction is hysteretic; a viscous equivalent is chosen).
    pub dmf_damping: f64,

    // --- Clutches ---
    /// Kinetic friction coefficient: the vehicle profile's clutch.
    pub mu_kinetic: f64,
    /// Static friction coefficient: the vehicle profile's clutch.
    pub mu_static: f64,
    /// Effective torque radius [m]: the vehicle profile's clutch.
    pub clutch_radius_m: f64,
    /// Friction surfaces per clutch: the vehicle profile's, 2. The Simscape example lists 4; each clutch of a
    /// dry DCT is a single disc (two faces), and 2 makes the paper's 3000 N give
    /// 0.31 * 0.13 * 2 * 3000 = 242 Nm static, matched to the 6DCT250's 250 Nm rating
    /// (with 4 it would be twice the rating); the simple model, which the TCU was tuned
    /// against, uses 2 too.
    pub clutch_surfaces: f64,
    /// Input shaft inertias with their clutch discs and fixed gears, odd and even:
    /// 0.0023, 0.0009 kg m^2 (Simscape DCT example).
    pub shaft_inertia: [f64; 2],
    /// Drag on a spinning input shaft (bearings, seals, churning): 0.002 Nm s/rad,
    /// chosen: a free odd shaft at 2000 rpm loses 0.4 Nm and coasts down in ~1 s.
    pub shaft_drag: f64,

    // --- Gears and synchronisers ---
    /// Gear ratios 1..6 and reverse: the vehicle profile's gearbox.
    pub ratios: [f64; 7],
    /// The two final drives (one per output shaft): the vehicle profile's.
    pub final_drive: [f64; 2],
    /// Output shaft (final drive) of each gear 1..6 and reverse: the vehicle profile's.
    pub gear_final_drive: [usize; 7],
    /// Synchroniser: time from a gear to neutral (selector fork travel out of the dog
    /// teeth): 0.05 s. Chosen; with `sync_engage_s` a gear-to-gear change on one shaft
    /// takes 0.2 s, inside the 150-250 ms of dry DCT synchronisers.
    pub sync_neutral_s: f64,
    /// Synchroniser: time from neutral to a gear (fork travel, cone synchronisation,
    /// dog engagement): 0.15 s. The gear engages when the time is up and the cone has
    /// matched the speeds (the blocker ring holds the sleeve until it has).
    pub sync_engage_s: f64,
    /// Synchroniser cone torque referred to the input shaft: 10 Nm. Chosen: matches the
    /// odd shaft's worst preselection (1st to 3rd at the 1-2 shift speed, 140 rad/s) in
    /// 0.0023 * 140 / 10 = 32 ms, well inside `sync_engage_s`.
    pub sync_torque_nm: f64,
    /// A shaft's synchroniser moves only while its clutch's normal force is below
    /// 50 N (a clutch this open drags < 4 Nm). Chosen.
    pub sync_open_force_n: f64,

    // --- Output and half shafts ---
    /// Inertia of each output shaft with its gears: 0.008 kg m^2 (Simscape DCT
    /// example's output inertia), reflected to the differential through its final drive.
    pub output_shaft_inertia: f64,
    /// Differential carrier and ring gear: 0.03 kg m^2. Chosen (steel ring gear of
    /// ~200 mm, ~5 kg); small against the reflected output shafts (0.27 kg m^2).
    pub differential_inertia: f64,
    /// Torsional stiffness of both half shafts together: 12000 Nm/rad (2 x 6000). Not
    /// public: FWD half shafts are 5000-10000 Nm/rad each in driveline-shuffle studies;
    /// this puts the first-gear shuffle mode at 2.9 Hz (typical 2-5 Hz).
    pub half_shaft_stiffness: f64,
    /// Half-shaft damping: 100 Nm s/rad, a damping ratio of ~0.08 of the first-gear
    /// shuffle mode (chosen; measured shuffle damping ratios are 0.05-0.15).
    pub half_shaft_damping: f64,

    // --- Vehicle ---
    /// Vehicle mass: 1600 kg (Simscape DCT example).
    pub mass_kg: f64,
    /// Tyre rolling radius: 0.312 m (Simscape DCT example).
    pub tyre_radius_m: f64,
    /// All four wheels' inertia: 2.0 kg m^2 (Simscape DCT example: 0.5 each). Front
    /// wheels sit behind the half shafts; the rear ones roll with the car; no tyre slip.
    pub wheel_inertia: f64,
    /// Aerodynamic drag coefficient: 0.31, a C-segment hatchback like the cars the
    /// 6DCT250 went into (Ford Focus III: about 0.30). The Simscape DCT example's 0.4 with
    /// 3 m^2 is a van's drag area (1.2 m^2, twice a hatchback's), which leaves a quarter
    /// pedal short of 100 km/h.
    pub cd: f64,
    /// Frontal area: 2.3 m^2 (C-segment hatchback, as `cd`).
    pub frontal_area_m2: f64,
    /// Air density: 1.2 kg/m^3 (20 degC, sea level).
    pub air_density: f64,
    /// Rolling resistance coefficient: 0.012 (passenger-car tyre on asphalt, textbook
    /// 0.010-0.015).
    pub rolling: f64,
    /// Brake torque at the wheels at full pedal: 0.8 g deceleration of 1600 kg on
    /// 0.312 m tyres, 3918 Nm (chosen, as the simple model).
    pub max_brake_nm: f64,

    // --- Integration ---
    /// Largest internal sub-step: 0.25 ms; `step(dt)` divides `dt` into equal sub-steps
    /// no longer than this (see the module's numerics).
    pub max_substep_s: f64,
}

impl Default for DrivelineParams {
    /// The built-in vehicle's driveline.
    fn default() -> Self {
        DrivelineParams::for_vehicle(&Vehicle::builtin())
    }
}

impl DrivelineParams {
    /// The driveline of `vehicle`: its gearbox and clutches from the profile, the rest
    /// as documented on each field.
    pub fn for_vehicle(vehicle: &Vehicle) -> Self {
        let (g, c) = (&vehicle.gearbox, &vehicle.clutch);
        DrivelineParams {
            primary_inertia: 0.13,
            full_load: [
                (0.0, 100.0),
                (1000.0, 160.0),
                (2000.0, 240.0),
                (4500.0, 250.0),
                (5500.0, 174.0),
                (7000.0, 120.0),
            ],
            friction: (10.0, 0.005),
            idle_rpm: 800.0,
            idle_kp: 0.3,
            idle_ki: 1.0,
            idle_max_nm: 60.0,
            torque_lag_s: 0.2,
            pedal_progression: 1.5,
            cutoff_rpm: 7000.0,
            stall_rpm: 300.0,
            torque_limit_nm: None,
            secondary_inertia: 0.07,
            dmf_stiffness: 600.0,
            dmf_damping: 2.0,
            mu_kinetic: c.mu_kinetic,
            mu_static: c.mu_static,
            clutch_radius_m: c.radius_m,
            clutch_surfaces: c.surfaces,
            shaft_inertia: [0.0023, 0.0009],
            shaft_drag: 0.002,
            ratios: g.ratios,
            final_drive: g.final_drives,
            gear_final_drive: g.gear_final_drive,
            sync_neutral_s: 0.05,
            sync_engage_s: 0.15,
            sync_torque_nm: 10.0,
            sync_open_force_n: 50.0,
            output_shaft_inertia: 0.008,
            differential_inertia: 0.03,
            half_shaft_stiffness: 12000.0,
            half_shaft_damping: 100.0,
            mass_kg: 1600.0,
            tyre_radius_m: 0.312,
            wheel_inertia: 2.0,
            cd: 0.31,
            frontal_area_m2: 2.3,
            air_density: 1.2,
            rolling: 0.012,
            max_brake_nm: 0.8 * 1600.0 * G * 0.312,
            max_substep_s: 0.25e-3,
        }
    }
}

impl DrivelineParams {
    /// Overall ratio (input shaft speed / differential speed) of a gear, negative for
    /// reverse (7); `None` for neutral or a gear that does not exist.
    pub fn overall_ratio(&self, gear: u8) -> Option<f64> {
        let i = match gear {
            1..=7 => usize::from(gear - 1),
            _ => return None,
        };
        let sign = if gear == 7 { -1.0 } else { 1.0 };
        Some(sign * self.ratios[i] * self.final_drive[self.gear_final_drive[i]])
    }

    /// Static (`stat`) or kinetic torque capacity of a clutch at a normal force [Nm].
    pub fn clutch_capacity_nm(&self, normal_force_n: f64, stat: bool) -> f64 {
        let mu = if stat {
            self.mu_static
        } else {
            self.mu_kinetic
        };
        mu * self.clutch_radius_m * self.clutch_surfaces * normal_force_n.max(0.0)
    }

    /// Inertia of wheels and vehicle at the wheel [kg m^2].
    pub fn vehicle_inertia(&self) -> f64 {
        self.mass_kg * self.tyre_radius_m.powi(2) + self.wheel_inertia
    }

    /// Inertia of the output (differential, both output shafts reflected) [kg m^2].
    pub fn output_inertia(&self) -> f64 {
        self.differential_inertia
            + self.output_shaft_inertia * self.final_drive.iter().map(|f| f * f).sum::<f64>()
    }

    /// Road load force [N] at a speed [m/s] on a grade [rad]: rolling resistance
    /// (against the motion), aerodynamic drag and the grade, positive against forward
    /// motion.
    pub fn road_load_n(&self, v_mps: f64, grade_rad: f64) -> f64 {
        self.mass_kg * G * self.rolling * grade_rad.cos() * v_mps.signum()
            + 0.5 * self.air_density * self.cd * self.frontal_area_m2 * v_mps * v_mps.abs()
            + self.mass_kg * G * grade_rad.sin()
    }

    pub(super) fn full_load_nm(&self, rpm: f64) -> f64 {
        let t = &self.full_load;
        if rpm <= t[0].0 {
            return t[0].1;
        }
        for w in t.windows(2) {
            if rpm <= w[1].0 {
                let a = (rpm - w[0].0) / (w[1].0 - w[0].0);
                return w[0].1 + a * (w[1].1 - w[0].1);
            }
        }
        t[t.len() - 1].1
    }

    /// Friction and pumping torque at a speed [Nm], against the rotation; it fades out
    /// below 50 rpm so that a stopped engine rests instead of chattering.
    pub(super) fn friction_nm(&self, rpm: f64) -> f64 {
        (self.friction.0 + self.friction.1 * rpm.abs()) * (rpm / 50.0).clamp(-1.0, 1.0)
    }
}
