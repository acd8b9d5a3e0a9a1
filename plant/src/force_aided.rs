//! The force-aided lever actuator of `dct-actuator` behind the plant's
//! [`ClutchActuator`] trait, and the plant built from it and the 4-DOF driveline.
//!
//! This is the `plant` binary's default model (`--model paper`) and what the
//! closed-loop tests of the paper's shift and of whole drives use.
use crate::driveline::FourDofDriveline;
use crate::model::{ActuatorCommand, ActuatorState, ClutchActuator};
use crate::{Plant, PHYSICS_STEP};
use dct_actuator::{ActuatorParams, ActuatorWithController, Command, Diaphragm, Variant};

/// One clutch actuator with its controller (the paper's cascade).
#[derive(Debug, Clone)]
pub struct ForceAidedActuator(pub ActuatorWithController);

impl ForceAidedActuator {
    pub fn new(params: ActuatorParams, variant: Variant, diaphragm: Diaphragm) -> Self {
        ForceAidedActuator(ActuatorWithController::new(params, variant, diaphragm))
    }

    /// Motor angle at which the plates touch [rad]: the end of the clearance, where the
    /// force lookup leaves zero. The TCU's fill phase aims here.
    pub fn kiss_angle_rad(&self) -> f64 {
        self.0.angle_for_force(1.0)
    }
}

impl ClutchActuator for ForceAidedActuator {
    fn step(&mut self, dt: f64, cmd: ActuatorCommand) {
        let c = match cmd {
            ActuatorCommand::Open => Command::Open,
            ActuatorCommand::Position(a) => Command::Position { motor_angle_rad: a },
            ActuatorCommand::Force(f) => Command::Force { normal_force_n: f },
        };
        self.0.step(dt, &c);
    }

    fn state(&self) -> ActuatorState {
        ActuatorState {
            motor_angle_rad: self.0.motor_angle_rad(),
            motor_current_a: self.0.motor_current_a(),
            motor_speed_rad_s: self.0.motor_speed_rad_s(),
            normal_force_n: self.0.normal_force_n(),
            electrical_power_w: self.0.electrical_power_w(),
        }
    }
}

/// The paper's plant: two force-aided actuators (upward diaphragm) and the 4-DOF driveline.
pub type PaperPlant = Plant<ForceAidedActuator, FourDofDriveline>;

/// A [`PaperPlant`] with the default parameters; `variant` selects the actuators
/// (with or without the assist spring, for the motor power comparison).
pub fn paper_plant(variant: Variant) -> PaperPlant {
    let a = ForceAidedActuator::new(ActuatorParams::default(), variant, Diaphragm::Upward);
    Plant::new([a.clone(), a], FourDofDriveline::default(), PHYSICS_STEP)
}
