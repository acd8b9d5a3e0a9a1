//! The vehicle profile: the values that both the TCU and the plant need, written once.
//!
//! A TCU is calibrated for one transmission in one car, and the plant simulates that
//! car; if the two kept their own copies of the gear ratios or the kiss points, a
//! change on one side would silently mismatch the other. Both read [`Vehicle`] from the
//! same TOML file instead ([`Vehicle::builtin`] is `vehicle/dct250.toml`, compiled in;
//! the binaries take `--vehicle FILE`). No I/O here: the caller reads the file.
#![forbid(unsafe_code)]

use serde::Deserialize;
use std::fmt;

/// The compiled-in profile (`vehicle/dct250.toml`).
pub const BUILTIN_TOML: &str = include_str!("../dct250.toml");

/// Gears 1..6 and reverse.
pub const GEARS: usize = 7;

/// One vehicle, as its profile file says.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Vehicle {
    pub name: String,
    pub gearbox: Gearbox,
    pub clutch: Clutch,
    pub actuator: Actuators,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gearbox {
    /// Gear ratios 1..6 and reverse [-].
    pub ratios: [f64; GEARS],
    /// The final drives, one per output shaft [-].
    pub final_drives: [f64; 2],
    /// Index into `final_drives` of each gear 1..6 and reverse.
    pub gear_final_drive: [usize; GEARS],
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Clutch {
    pub mu_kinetic: f64,
    pub mu_static: f64,
    /// Effective torque radius [m].
    pub radius_m: f64,
    /// Friction surfaces per clutch [-].
    pub surfaces: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Actuators {
    pub force_aided: Actuator,
    pub simple: Actuator,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Actuator {
    /// Motor angle at which the plates touch [rad].
    pub kiss_angle_rad: f64,
}

/// Which clutch actuators the car has (the plant's `--model`, the TCU's `--actuator`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActuatorKind {
    /// The paper's force-aided lever actuators.
    ForceAided,
    /// First-order actuators, for fast tests.
    Simple,
}

/// Why a profile was refused.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleError(String);

impl fmt::Display for VehicleError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for VehicleError {}

impl Vehicle {
    /// The compiled-in profile. It is checked by a test, so this cannot fail at run time.
    pub fn builtin() -> Vehicle {
        Vehicle::from_toml(BUILTIN_TOML).unwrap_or_else(|e| panic!("vehicle/dct250.toml: {e}"))
    }

    /// Parses and checks a profile; the error names the field at fault.
    pub fn from_toml(text: &str) -> Result<Vehicle, VehicleError> {
        let v: Vehicle = toml::from_str(text).map_err(|e| VehicleError(e.to_string()))?;
        v.check()?;
        Ok(v)
    }

    fn check(&self) -> Result<(), VehicleError> {
        let bad = |what: String| Err(VehicleError(what));
        let positive = |x: f64| x.is_finite() && x > 0.0;
        let g = &self.gearbox;
        if let Some(i) = g.ratios.iter().position(|r| !positive(*r)) {
            return bad(format!("gearbox.ratios[{i}] must be a positive number"));
        }
        if !g.ratios[..6].windows(2).all(|w| w[0] > w[1]) {
            return bad("gearbox.ratios: gears 1..6 must have falling ratios".into());
        }
        if let Some(i) = g.final_drives.iter().position(|r| !positive(*r)) {
            return bad(format!(
                "gearbox.final_drives[{i}] must be a positive number"
            ));
        }
        if let Some(i) = g
            .gear_final_drive
            .iter()
            .position(|&k| k >= g.final_drives.len())
        {
            return bad(format!("gearbox.gear_final_drive[{i}] must be 0 or 1"));
        }
        let c = &self.clutch;
        for (name, x) in [
            ("mu_kinetic", c.mu_kinetic),
            ("mu_static", c.mu_static),
            ("radius_m", c.radius_m),
            ("surfaces", c.surfaces),
        ] {
            if !positive(x) {
                return bad(format!("clutch.{name} must be a positive number"));
            }
        }
        if c.mu_static < c.mu_kinetic {
            return bad("clutch.mu_static must not be below clutch.mu_kinetic".into());
        }
        for (name, a) in [
            ("force_aided", &self.actuator.force_aided),
            ("simple", &self.actuator.simple),
        ] {
            if !positive(a.kiss_angle_rad) {
                return bad(format!(
                    "actuator.{name}.kiss_angle_rad must be a positive number"
                ));
            }
        }
        Ok(())
    }

    /// Gear ratio times its final drive, for gear index 0..=6 (1..6, reverse), unsigned.
    pub fn overall_ratio(&self, index: usize) -> f64 {
        let g = &self.gearbox;
        g.ratios[index] * g.final_drives[g.gear_final_drive[index]]
    }

    /// The final drive of each gear 1..6 and reverse.
    pub fn final_drive_per_gear(&self) -> [f64; GEARS] {
        let g = &self.gearbox;
        g.gear_final_drive.map(|k| g.final_drives[k])
    }

    /// Clutch torque per newton of normal force with kinetic friction [Nm/N]:
    /// mu * radius * surfaces.
    pub fn clutch_torque_per_newton(&self) -> f64 {
        let c = &self.clutch;
        c.mu_kinetic * c.radius_m * c.surfaces
    }

    pub fn actuator(&self, kind: ActuatorKind) -> &Actuator {
        match kind {
            ActuatorKind::ForceAided => &self.actuator.force_aided,
            ActuatorKind::Simple => &self.actuator.simple,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_builtin_profile_is_valid_and_gives_the_6dct250_figures() {
        let v = Vehicle::builtin();
        // 1st: 3.917 * 3.89 = 15.237; reverse: 3.508 * 4.35 = 15.260.
        assert!((v.overall_ratio(0) - 15.237).abs() < 1e-3);
        assert!((v.overall_ratio(6) - 15.260).abs() < 1e-3);
        assert_eq!(
            v.final_drive_per_gear(),
            [3.89, 3.89, 4.35, 4.35, 3.89, 3.89, 4.35]
        );
        // 0.30 * 0.13 m * 2 = 0.078 Nm per N: 3000 N hold 234 Nm.
        assert!((v.clutch_torque_per_newton() * 3000.0 - 234.0).abs() < 1e-9);
        assert_eq!(v.actuator(ActuatorKind::ForceAided).kiss_angle_rad, 8.29);
    }

    #[test]
    fn bad_profiles_are_refused_naming_the_field() {
        let with = |from: &str, to: &str| {
            let t = BUILTIN_TOML.replacen(from, to, 1);
            assert_ne!(t, BUILTIN_TOML, "{from} not in the profile");
            Vehicle::from_toml(&t).unwrap_err().to_string()
        };
        assert!(with("3.917,", "-1.0,").contains("gearbox.ratios[0]"));
        assert!(with("2.429,", "4.0,").contains("falling"));
        assert!(
            with("[0, 0, 1, 1, 0, 0, 1]", "[0, 0, 2, 1, 0, 0, 1]").contains("gear_final_drive[2]")
        );
        assert!(with("mu_static = 0.31", "mu_static = 0.2").contains("mu_static"));
        assert!(
            with("kiss_angle_rad = 8.0", "kiss_angle_rad = 0.0").contains("simple.kiss_angle_rad")
        );
        assert!(with("radius_m = 0.13", "radius_mm = 130").contains("radius"));
        assert!(with("surfaces = 2.0", "surfaces = \"two\"").contains("surfaces"));
    }
}
