//! The interfaces between the plant node and its physics.
//!
//! The plant node speaks CAN; the models behind these traits know nothing of frames.
//! The paper's models fill them in ([`crate::force_aided`]: the force-aided lever
//! actuators; [`crate::driveline`]: the 4-DOF driveline), and so do the first-order
//! models of [`crate::simple`], kept for fast tests of the node itself.

/// Actuator controller command, as `TCU_Cn_Mode` and its targets say.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum ActuatorCommand {
    /// Release the clutch (the clutches are normally open).
    #[default]
    Open,
    /// Track a motor angle [rad].
    Position(f64),
    /// Track a clutch normal force [N].
    Force(f64),
}

/// What an actuator reports (the fields of `ACTn_Status`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorState {
    pub motor_angle_rad: f64,
    pub motor_current_a: f64,
    pub motor_speed_rad_s: f64,
    pub normal_force_n: f64,
    /// Electrical power into the motor [W] (terminal voltage times current; negative
    /// while it brakes and feeds back): `ACT_Power`.
    pub electrical_power_w: f64,
}

/// One clutch actuator with its controller.
pub trait ClutchActuator {
    /// Advances by `dt` seconds under `cmd`.
    fn step(&mut self, dt: f64, cmd: ActuatorCommand);
    fn state(&self) -> ActuatorState;
}

/// Inputs of the driveline besides the clutch forces.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DrivelineInputs {
    pub throttle_pct: f64,
    pub brake_pct: f64,
    /// Clutch normal forces [N], clutch 1 (odd) and clutch 2 (even, reverse).
    pub normal_force_n: [f64; 2],
    /// Gears commanded on the odd and the even shaft (0 = none, 7 = reverse).
    pub preselect: [u8; 2],
    /// Road grade [rad], positive uphill.
    pub grade_rad: f64,
    /// Engine torque limit the TCU requests (`TCU_EngineTorqueLimit`) [Nm]; None: no limit.
    pub torque_limit_nm: Option<f64>,
}

/// What the driveline reports (the fields of `ENG_Status` and `DCT_Status`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DrivelineState {
    pub engine_rpm: f64,
    pub engine_torque_nm: f64,
    pub throttle_pct: f64,
    pub input_rpm: [f64; 2],
    pub output_rpm: f64,
    pub vehicle_kmh: f64,
    pub output_torque_nm: f64,
    pub engaged: [u8; 2],
    /// Clutch torques [Nm], positive from the engine into the gearbox.
    pub clutch_torque_nm: [f64; 2],
    /// Whether each clutch is locked (no slip).
    pub locked: [bool; 2],
}

/// The engine and the dual-clutch driveline.
pub trait Driveline {
    fn step(&mut self, dt: f64, inputs: &DrivelineInputs);
    fn state(&self) -> DrivelineState;
}
