//! Parameters: one struct per TOML section of `actuator/config/actuator.toml`.
//!
//! The values, their units and their reasons (sourced / chosen / calibrated) are documented in
//! that file, which is the single source of the numbers: [`ActuatorParams::default`] parses the
//! copy compiled into the crate, so the defaults always equal the file.

use serde::{Deserialize, Serialize};
use std::fmt;

/// The TOML text compiled into the crate (the defaults).
pub const DEFAULT_TOML: &str = include_str!("../config/actuator.toml");

/// Why a parameter text was refused. Its `Display` is one line, so that a command line
/// tool can print it as it is.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamsError {
    /// Not TOML, or not the layout of `config/actuator.toml` (line and column are 1-based).
    Parse {
        /// Line of the offending text, if the parser located it.
        line: Option<usize>,
        /// Column of the offending text, if the parser located it.
        column: Option<usize>,
        /// The parser's message.
        message: String,
    },
    /// Parsed, but a value is out of its range or a table is malformed.
    Invalid(String),
}

impl fmt::Display for ParamsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamsError::Parse {
                line: Some(l),
                column: Some(c),
                message,
            } => write!(
                f,
                "parsing actuator parameters: line {l}, column {c}: {message}"
            ),
            ParamsError::Parse { message, .. } => {
                write!(f, "parsing actuator parameters: {message}")
            }
            ParamsError::Invalid(m) => write!(f, "invalid actuator parameters: {m}"),
        }
    }
}

impl std::error::Error for ParamsError {}

/// `Err(ParamsError::Invalid(..))` from a format string (the validation's early return).
macro_rules! bail {
    ($($arg:tt)*) => {
        return Err(ParamsError::Invalid(format!($($arg)*)))
    };
}

impl ParamsError {
    fn parse(text: &str, e: &toml::de::Error) -> Self {
        // toml's own Display quotes the source over several lines; a tool wants one.
        let at = e.span().map(|s| {
            let before = &text[..s.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
            (line, column)
        });
        ParamsError::Parse {
            line: at.map(|a| a.0),
            column: at.map(|a| a.1),
            message: e.message().trim().replace('\n', " "),
        }
    }
}

/// Electrical supply and the motor's current limit.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Supply {
    /// Battery voltage at the H-bridge, V.
    pub voltage_v: f64,
    /// Software current limit of the position loop's output, A.
    pub current_limit_a: f64,
}

/// Brushed DC motor.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Motor {
    /// Armature circuit resistance, ohm.
    pub resistance_ohm: f64,
    /// Armature inductance, H.
    pub inductance_h: f64,
    /// Torque constant, N m/A (equal to the back-EMF constant in V s/rad).
    pub torque_constant_nm_per_a: f64,
    /// Rotor + screw inertia, kg m^2.
    pub inertia_kg_m2: f64,
    /// Viscous friction, N m s/rad.
    pub viscous_nm_s_per_rad: f64,
    /// Kinetic Coulomb friction torque, N m.
    pub coulomb_nm: f64,
}

/// Ball screw.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Screw {
    /// Lead (nut travel per revolution), m.
    pub lead_m: f64,
    /// Efficiency when the motor drives the load, 1.
    pub efficiency_drive: f64,
    /// Efficiency when the load back-drives the motor, 1.
    pub efficiency_back: f64,
}

/// Slider (nut carriage) with Coulomb stick/slip friction.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Slider {
    /// Kinetic friction force, N.
    pub coulomb_n: f64,
    /// Static (breakaway) friction force, N.
    pub static_n: f64,
    /// Mass, kg.
    pub mass_kg: f64,
}

/// Lever about the fixed pivot O.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Lever {
    /// Arm O-B to the slider, m.
    pub arm_slider_m: f64,
    /// Arm O-C to the piston, m.
    pub arm_piston_m: f64,
    /// Inertia about O, kg m^2.
    pub inertia_kg_m2: f64,
}

/// Rotating preloaded assist spring.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Spring {
    /// Distance from the lever pivot O to the spring pivot S, m.
    pub pivot_distance_m: f64,
    /// Radius of the spring pin on the lever, m.
    pub arm_m: f64,
    /// Preload with the clutch open, N.
    pub preload_n: f64,
    /// Spring rate, N/m.
    pub stiffness_n_per_m: f64,
}

/// The paper's "existing production actuator" (moving-pivot lever, appendix).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Existing {
    /// Lever length C-B, m.
    pub lever_length_m: f64,
    /// Roller-to-B arm at 0 rad, m.
    pub arm_spring_open_m: f64,
    /// Roller screw lead, m.
    pub screw_lead_m: f64,
    /// Main spring preload at zero lever angle, N.
    pub spring_preload_n: f64,
    /// Main spring rate, N/m.
    pub spring_stiffness_n_per_m: f64,
    /// Lever inertia about the roller, kg m^2.
    pub lever_inertia_kg_m2: f64,
    /// Lever rotational damping, N m s/rad.
    pub lever_damping_nm_s_per_rad: f64,
}

/// Controller gains and period.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ControllerParams {
    /// Sample period of the position and current loops, s.
    pub period_s: f64,
    /// Position loop proportional gain, A/rad.
    pub position_kp_a_per_rad: f64,
    /// Position loop integral gain, A/(rad s).
    pub position_ki_a_per_rad_s: f64,
    /// Position loop derivative gain on the measured speed, A s/rad.
    pub position_kd_a_s_per_rad: f64,
    /// Current loop proportional gain, V/A.
    pub current_kp_v_per_a: f64,
    /// Current loop integral gain, V/(A s).
    pub current_ki_v_per_a_s: f64,
}

/// Integration settings.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Integration {
    /// Integration sub-steps per controller period.
    pub substeps_per_period: u32,
    /// Lever sub-steps per integration step (existing actuator only).
    pub existing_lever_substeps: u32,
}

/// One diaphragm characteristic as tables vs piston travel.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct DiaphragmTable {
    /// Piston travel at C, mm (strictly increasing).
    pub travel_mm: Vec<f64>,
    /// Clutch normal force, N (non-decreasing).
    pub normal_force_n: Vec<f64>,
    /// Force of the diaphragm on the piston, N.
    pub piston_force_n: Vec<f64>,
}

/// Both diaphragm characteristics.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Diaphragms {
    /// Monotonic ("upward force-travel characteristic").
    pub upward: DiaphragmTable,
    /// With a falling segment ("downward force-travel characteristic").
    pub downward: DiaphragmTable,
}

/// All parameters of the actuator model; see `actuator/config/actuator.toml`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ActuatorParams {
    /// Supply.
    pub supply: Supply,
    /// Motor.
    pub motor: Motor,
    /// Ball screw.
    pub screw: Screw,
    /// Slider.
    pub slider: Slider,
    /// Lever.
    pub lever: Lever,
    /// Assist spring.
    pub spring: Spring,
    /// Existing production actuator.
    pub existing: Existing,
    /// Controller.
    pub controller: ControllerParams,
    /// Integration.
    pub integration: Integration,
    /// Diaphragm tables.
    pub diaphragm: Diaphragms,
}

impl Default for ActuatorParams {
    fn default() -> Self {
        // The compiled-in file is checked by the unit test `default_file_parses`.
        Self::from_toml_str(DEFAULT_TOML).expect("compiled-in actuator.toml is valid")
    }
}

impl ActuatorParams {
    /// Parse and validate parameters from TOML text (reading a file is the caller's job:
    /// this crate does no I/O).
    pub fn from_toml_str(text: &str) -> Result<Self, ParamsError> {
        let p: ActuatorParams = toml::from_str(text).map_err(|e| ParamsError::parse(text, &e))?;
        p.validate()?;
        Ok(p)
    }

    /// Check signs, ranges and table shapes.
    pub fn validate(&self) -> Result<(), ParamsError> {
        let pos = [
            ("supply.voltage_v", self.supply.voltage_v),
            ("supply.current_limit_a", self.supply.current_limit_a),
            ("motor.resistance_ohm", self.motor.resistance_ohm),
            ("motor.inductance_h", self.motor.inductance_h),
            (
                "motor.torque_constant_nm_per_a",
                self.motor.torque_constant_nm_per_a,
            ),
            ("motor.inertia_kg_m2", self.motor.inertia_kg_m2),
            ("screw.lead_m", self.screw.lead_m),
            ("lever.arm_slider_m", self.lever.arm_slider_m),
            ("lever.arm_piston_m", self.lever.arm_piston_m),
            ("spring.pivot_distance_m", self.spring.pivot_distance_m),
            ("spring.arm_m", self.spring.arm_m),
            ("existing.lever_length_m", self.existing.lever_length_m),
            ("existing.screw_lead_m", self.existing.screw_lead_m),
            (
                "existing.lever_inertia_kg_m2",
                self.existing.lever_inertia_kg_m2,
            ),
            ("controller.period_s", self.controller.period_s),
        ];
        for (name, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                bail!("{name} must be finite and > 0 (got {v})");
            }
        }
        for (name, v) in [
            ("screw.efficiency_drive", self.screw.efficiency_drive),
            ("screw.efficiency_back", self.screw.efficiency_back),
        ] {
            if !(v > 0.0 && v <= 1.0) {
                bail!("{name} must be in (0, 1] (got {v})");
            }
        }
        if self.spring.arm_m >= self.spring.pivot_distance_m {
            bail!("spring.arm_m must be smaller than spring.pivot_distance_m");
        }
        if self.slider.static_n < self.slider.coulomb_n {
            bail!("slider.static_n must be >= slider.coulomb_n");
        }
        if self.integration.substeps_per_period == 0
            || self.integration.existing_lever_substeps == 0
        {
            bail!("integration sub-step counts must be >= 1");
        }
        for (name, t) in [
            ("upward", &self.diaphragm.upward),
            ("downward", &self.diaphragm.downward),
        ] {
            let n = t.travel_mm.len();
            if n < 2 || t.normal_force_n.len() != n || t.piston_force_n.len() != n {
                bail!("diaphragm.{name}: the three arrays need the same length >= 2");
            }
            if t.travel_mm.windows(2).any(|w| w[1] <= w[0]) {
                bail!("diaphragm.{name}.travel_mm must be strictly increasing");
            }
            if t.normal_force_n.windows(2).any(|w| w[1] < w[0]) {
                bail!("diaphragm.{name}.normal_force_n must be non-decreasing");
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_file_parses() {
        let p = ActuatorParams::from_toml_str(DEFAULT_TOML);
        assert!(p.is_ok(), "{p:?}");
    }

    #[test]
    fn bad_file_is_an_error_not_a_panic() {
        assert!(ActuatorParams::from_toml_str("[supply]\nvoltage_v = 12").is_err());
        let e = ActuatorParams::from_toml_str("[supply]\nvoltage_v = =").unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("line 2") && !msg.contains('\n'), "{msg}");
        let mut p = ActuatorParams::default();
        p.screw.efficiency_drive = 1.5;
        assert!(p.validate().is_err());
    }
}
