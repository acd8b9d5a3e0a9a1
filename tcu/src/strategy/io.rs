//! What the strategy reads (driver and plant) and what it commands (clutches, gears).
use super::{Phase, Refusal};
use std::time::Duration;

/// A gear as the TCU counts it: 0 is neutral, 1..=6 forward, 7 reverse (the DBC's values).
pub type Gear = u8;
pub const NEUTRAL: Gear = 0;
pub const REVERSE: Gear = 7;

/// Which clutch (and input shaft) carries a gear.
pub fn clutch_of(gear: Gear) -> Option<usize> {
    match gear {
        1 | 3 | 5 => Some(0),
        2 | 4 | 6 | REVERSE => Some(1),
        _ => None,
    }
}

/// Selector lever position (DBC `DRV_Selector`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Selector {
    #[default]
    P,
    R,
    N,
    D,
    M,
}

/// Paddle request (DBC `DRV_ShiftRequest`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ShiftRequest {
    #[default]
    None,
    Up,
    Down,
}

/// Actuator controller command for one clutch (DBC `TCU_Cn_Mode` and targets).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum ClutchCmd {
    #[default]
    Open,
    /// Motor angle target [rad].
    Position(f64),
    /// Normal force target [N].
    Force(f64),
}

/// What the TCU knows of the driver and the plant (latest decoded values).
#[derive(Debug, Clone, Copy, Default)]
pub struct Inputs {
    pub selector: Selector,
    pub throttle_pct: f64,
    pub brake_pct: f64,
    pub engine_rpm: f64,
    pub engine_torque_nm: f64,
    /// Input shaft speeds [rpm], shaft 1 odd, shaft 2 even.
    pub input_rpm: [f64; 2],
    pub vehicle_kmh: f64,
    /// Output shaft speed [rpm] (`DCT_OutputSpeed`): times a gear's overall ratio, the
    /// engine speed that gear would give.
    pub output_rpm: f64,
    /// Gears the synchronisers have engaged (0 = none) on the odd and the even shaft.
    pub engaged: [Gear; 2],
    pub motor_angle_rad: [f64; 2],
    /// Motor speeds [rad/s] and how old the `ACTn_Status` they came from is: the fill
    /// extrapolates the angle to now, so its braking point does not depend on where
    /// the plant's status falls within the TCU's cycle.
    pub motor_speed_rad_s: [f64; 2],
    pub motor_age: [Duration; 2],
    pub normal_force_n: [f64; 2],
    /// Motor currents [A] (`ACTn_MotorCurrent`): only the actuator self-test reads them.
    pub motor_current_a: [f64; 2],
    /// Every plant status message is being received (none timed out).
    pub plant_ok: bool,
    /// `DRV_Inputs` is being received; while it is not, throttle is zero and no new
    /// shift starts.
    pub driver_ok: bool,
    /// Paddle request, acted on at its rising edge.
    pub shift_request: ShiftRequest,
}

/// What the strategy commands.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Outputs {
    pub clutch: [ClutchCmd; 2],
    /// Preselection per shaft (odd, even); 0 = none.
    pub preselect: [Gear; 2],
    pub gear_actual: Gear,
    pub gear_target: Gear,
    pub phase: Phase,
    /// Why the last manual request was refused (None once one is honoured).
    pub refused: Refusal,
    /// Engine torque limit requested from the engine [Nm] (`TCU_EngineTorqueLimit`);
    /// None: no limit.
    pub torque_limit_nm: Option<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn odd_gears_run_on_clutch_1_and_even_gears_and_reverse_on_clutch_2() {
        let k: Vec<_> = (0..=8).map(clutch_of).collect();
        assert_eq!(
            k,
            [
                None,
                Some(0),
                Some(1),
                Some(0),
                Some(1),
                Some(0),
                Some(1),
                Some(1),
                None
            ]
        );
    }

    #[test]
    fn the_default_outputs_are_the_safe_state() {
        let o = Outputs::default();
        assert_eq!(o.clutch, [ClutchCmd::Open; 2]);
        assert_eq!((o.preselect, o.gear_actual, o.gear_target), ([0, 0], 0, 0));
        assert_eq!((o.phase, o.refused), (Phase::Idle, Refusal::None));
        assert_eq!(o.torque_limit_nm, None);
    }
}
