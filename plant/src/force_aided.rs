//! The force-aided lever actuator of `dct-actuator` behind the plant's
//! [`ClutchActuator`] trait, and the plant built from it and the 4-DOF driveline.
//!
//! This is the `plant` binary's default model (`--model paper`) and what the
//! closed-loop tests of the paper's shift and of whole drives use.
use crate::driveline::FourDofDriveline;
use crate::model::{ActuatorCommand, ActuatorState, ClutchActuator};
use crate::{Plant, PHYSICS_STEP};
use dct_actuator::{ActuatorParams, ActuatorWithController, Command, Diaphragm, Variant};

/// One clutch actuator with its controller (the paper's cascade), fed from the bus.
///
/// The TCU sends a new target every `TCU_ClutchCmd` cycle (10 ms), so a force or
/// position ramp arrives as a staircase. Fed straight to the position loop, each step
/// of it is a jump that the loop chases at its 8 A limit and then brakes: the motor
/// runs in 10 ms current pulses (measured: +7.8 A / -1.5 A alternating through the
/// end phase's clamp), which wastes copper losses and hides what the assist spring
/// saves. Drives that take set points from a cyclic bus interpolate between them
/// (CANopen CiA 402 "interpolated position mode", linear interpolation over one
/// communication cycle), and so does this one for force commands: on a new force
/// target, the motor angle reference moves linearly from where it is to the
/// target's angle over one `TCU_ClutchCmd` cycle, one cycle of delay on a ramp.
/// Position commands are targets to reach as fast as the current limit allows
/// (CiA 402's "profile position mode"), as the fill needs: the TCU brakes the motor
/// by switching its target just before the kiss point, and a cycle of delay there
/// makes the plates touch (measured: 184 N on the on-coming clutch during the
/// fill, a tie-up). `Open` is a safety reaction (lost commands, P, N) and is not
/// interpolated either.
#[derive(Debug, Clone)]
pub struct ForceAidedActuator {
    pub inner: ActuatorWithController,
    setpoint: Interpolator,
}

/// Linear set-point interpolation over one command cycle.
#[derive(Debug, Clone, Copy)]
struct Interpolator {
    /// The reference now [rad].
    now_rad: f64,
    /// The last target received [rad].
    target_rad: f64,
    /// Reference rate towards the target [rad/s].
    rate_rad_s: f64,
}

impl Interpolator {
    /// Length of the interpolation: one `TCU_ClutchCmd` cycle [s] (from the DBC).
    fn cycle_s() -> f64 {
        dct_dbc::TcuClutchCmd::MESSAGE_CYCLE_TIME_MS as f64 * 1e-3
    }

    /// The reference after `dt_s`, given the latest target.
    fn advance(&mut self, dt_s: f64, target_rad: f64) -> f64 {
        if target_rad != self.target_rad {
            self.target_rad = target_rad;
            self.rate_rad_s = (target_rad - self.now_rad) / Self::cycle_s();
        }
        let next = self.now_rad + self.rate_rad_s * dt_s;
        // Stop on the target, from either side.
        self.now_rad = if (target_rad - next) * self.rate_rad_s <= 0.0 {
            target_rad
        } else {
            next
        };
        self.now_rad
    }

    /// At rest on `rad` (the reference of a position command or of `Open`).
    fn at(rad: f64) -> Self {
        Interpolator {
            now_rad: rad,
            target_rad: rad,
            rate_rad_s: 0.0,
        }
    }
}

impl ForceAidedActuator {
    pub fn new(params: ActuatorParams, variant: Variant, diaphragm: Diaphragm) -> Self {
        ForceAidedActuator {
            inner: ActuatorWithController::new(params, variant, diaphragm),
            setpoint: Interpolator::at(0.0),
        }
    }

    /// Motor angle at which the plates touch [rad]: the end of the clearance, where the
    /// force lookup leaves zero. The TCU's fill phase aims here.
    pub fn kiss_angle_rad(&self) -> f64 {
        self.inner.angle_for_force(1.0)
    }

    /// Where this clutch's plates touch [rad], its wear included: the motor angle at
    /// which the normal force leaves zero, found by bisection on the mechanics (lever
    /// geometry and the worn diaphragm table), not from the force lookup; what
    /// kiss-point learning should find. The force-aided and no-spring variants.
    pub fn true_kiss_angle_rad(&self) -> f64 {
        let act = self.inner.actuator();
        let pressed = |theta: f64| {
            act.diaphragm_model()
                .normal_force(act.fa_piston_travel(theta))
                > 0.0
        };
        let (mut lo, mut hi) = (0.0, 36.0);
        while hi - lo > 1e-6 {
            let mid = 0.5 * (lo + hi);
            if pressed(mid) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        hi
    }

    /// Wears the clutch's linings by `wear_mm` of piston travel [mm] (see
    /// `dct_actuator::model::DiaphragmModel::wear_m`): about 25 rad of motor angle
    /// per mm later kiss point.
    pub fn set_lining_wear_mm(&mut self, wear_mm: f64) {
        self.inner.set_lining_wear_m(wear_mm * 1e-3);
    }
}

impl ClutchActuator for ForceAidedActuator {
    fn step(&mut self, dt: f64, cmd: ActuatorCommand) {
        // After an Open or a position command, the next force ramp starts from where
        // the loop was aiming.
        let c = match cmd {
            ActuatorCommand::Open => {
                self.setpoint = Interpolator::at(0.0);
                Command::Open
            }
            ActuatorCommand::Position(a) => {
                self.setpoint = Interpolator::at(a);
                Command::Position { motor_angle_rad: a }
            }
            ActuatorCommand::Force(f) => {
                let target_rad = self.inner.angle_for_force(f);
                Command::Position {
                    motor_angle_rad: self.setpoint.advance(dt, target_rad),
                }
            }
        };
        self.inner.step(dt, &c);
    }

    fn state(&self) -> ActuatorState {
        ActuatorState {
            motor_angle_rad: self.inner.motor_angle_rad(),
            motor_current_a: self.inner.motor_current_a(),
            motor_speed_rad_s: self.inner.motor_speed_rad_s(),
            normal_force_n: self.inner.normal_force_n(),
            electrical_power_w: self.inner.electrical_power_w(),
        }
    }
}

/// The paper's plant: two force-aided actuators (upward diaphragm) and the 4-DOF driveline.
pub type PaperPlant = Plant<ForceAidedActuator, FourDofDriveline>;

/// A [`PaperPlant`] with the default parameters; `variant` selects the actuators
/// (with or without the assist spring, for the motor power comparison).
pub fn paper_plant(variant: Variant) -> PaperPlant {
    paper_plant_for(&dct_vehicle::Vehicle::builtin(), variant)
}

/// [`paper_plant`] in `vehicle` (its gearbox and clutches).
pub fn paper_plant_for(vehicle: &dct_vehicle::Vehicle, variant: Variant) -> PaperPlant {
    paper_plant_worn(vehicle, variant, [0.0; 2])
}

/// [`paper_plant_for`] with each clutch's linings worn by `wear_mm` [mm of piston
/// travel] (see [`ForceAidedActuator::set_lining_wear_mm`]).
pub fn paper_plant_worn(
    vehicle: &dct_vehicle::Vehicle,
    variant: Variant,
    wear_mm: [f64; 2],
) -> PaperPlant {
    let condition = wear_mm.map(|wear_mm| Condition {
        wear_mm,
        ..Condition::default()
    });
    paper_plant_in(vehicle, variant, condition)
}

/// The largest lining wear `plant --clutch-wear` takes [mm]: 0.15 mm is 3.8 rad, within the 4 rad LearnKissPoints searches
/// past the new clutch's kiss point.
pub const MAX_WEAR_MM: f64 = 0.15;

/// `--clutch-wear MM[,MM]`: one wear for both clutches, or odd and even.
pub fn parse_wear(s: &str) -> Result<[f64; 2], String> {
    let one = |v: &str| -> Result<f64, String> {
        let w: f64 = v
            .trim()
            .parse()
            .map_err(|_| format!("{v:?} is not a number of mm"))?;
        if !(0.0..=MAX_WEAR_MM).contains(&w) {
            return Err(format!("{w} mm is outside 0..{MAX_WEAR_MM} mm"));
        }
        Ok(w)
    };
    match s.split(',').collect::<Vec<_>>().as_slice() {
        [both] => one(both).map(|w| [w; 2]),
        [odd, even] => Ok([one(odd)?, one(even)?]),
        _ => Err("one value for both clutches, or ODD,EVEN".into()),
    }
}

/// What a worn plant says at start-up: where each clutch's plates touch [rad of motor
/// angle], where 0x31 LearnKissPoints should find them (`plant`, `dct-sim serve`).
pub fn plates_touch_line(plant: &PaperPlant, wear_mm: [f64; 2]) -> String {
    let kiss = [0, 1].map(|k| {
        plant
            .actuator_model(k)
            .map_or(f64::NAN, |a| a.true_kiss_angle_rad())
    });
    format!(
        "clutch lining wear {} mm, {} mm: the plates touch at {:.3} rad, {:.3} rad of motor angle",
        wear_mm[0], wear_mm[1], kiss[0], kiss[1]
    )
}

/// A clutch and its actuator as the car has them: `plant --clutch-wear` and
/// `plant --seized-actuator`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Condition {
    /// Lining wear [mm of piston travel] (see [`ForceAidedActuator::set_lining_wear_mm`]).
    pub wear_mm: f64,
    /// The ball screw is seized: the slider's friction is [`SEIZED_SLIDER_N`].
    pub seized: bool,
}

/// Friction of a seized ball screw's slider [N], kinetic and breakaway: 20 kN, about
/// 30 times what the motor's 8 A push through the 2 mm lead (0.223 N m / 0.318 mm/rad
/// = 0.70 kN), so the motor stalls at its current limit. Chosen: a fault, not a wear.
pub const SEIZED_SLIDER_N: f64 = 20_000.0;

/// [`paper_plant_for`] with each clutch and actuator in `condition`.
pub fn paper_plant_in(
    vehicle: &dct_vehicle::Vehicle,
    variant: Variant,
    condition: [Condition; 2],
) -> PaperPlant {
    let actuators = condition.map(|c| {
        let mut params = ActuatorParams::default();
        if c.seized {
            params.slider.coulomb_n = SEIZED_SLIDER_N;
            params.slider.static_n = SEIZED_SLIDER_N;
        }
        let mut a = ForceAidedActuator::new(params, variant, Diaphragm::Upward);
        a.set_lining_wear_mm(c.wear_mm);
        a
    });
    let driveline = FourDofDriveline::new(crate::driveline::DrivelineParams::for_vehicle(vehicle));
    Plant::new(actuators, driveline, PHYSICS_STEP)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Mean electrical power |u i| [W] of the on-coming actuator while the TCU ramps
    /// the force from 800 N to 3000 N in 0.3 s, a new set point every 10 ms (the end
    /// phase's clamp), stepped at the plant's 1 ms, until 50 ms after the ramp;
    /// `interpolate: false` feeds the staircase as position targets, as the plant did
    /// before.
    fn clamp_mean_power_w(interpolate: bool) -> f64 {
        let mut a = ForceAidedActuator::new(
            ActuatorParams::default(),
            Variant::ForceAided,
            Diaphragm::Upward,
        );
        let dt = PHYSICS_STEP.as_secs_f64();
        let mut cmd = ActuatorCommand::Force(800.0);
        let (mut sum, mut n) = (0.0, 0.0);
        for ms in 0..800 {
            if (300..=600).contains(&ms) && ms % 10 == 0 {
                let f = 800.0 + 2200.0 * f64::from(ms - 300) / 300.0;
                cmd = if interpolate {
                    ActuatorCommand::Force(f)
                } else {
                    ActuatorCommand::Position(a.inner.angle_for_force(f))
                };
            }
            a.step(dt, cmd);
            if (300..650).contains(&ms) {
                sum += a.state().electrical_power_w.abs();
                n += 1.0;
            }
        }
        let s = a.state();
        assert!((s.normal_force_n - 3000.0).abs() < 30.0, "{s:?}");
        sum / n
    }

    /// The seized ball screw holds against everything the motor can push, and the
    /// README says by how much: `friction 20 kN, 30 times what the motor's 8 A can push`.
    #[test]
    fn a_seized_screw_outpushes_the_motor_as_the_readme_says() {
        let p = ActuatorParams::default();
        // Current limit x torque constant through the screw (lead / 2 pi per radian) [N].
        let push_n = p.supply.current_limit_a * p.motor.torque_constant_nm_per_a
            / (p.screw.lead_m / (2.0 * std::f64::consts::PI));
        let times = SEIZED_SLIDER_N / push_n;
        assert!(
            times > 10.0,
            "the seized screw must stall the motor: {times:.1}x"
        );
        let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md"))
            .expect("README.md");
        let said = readme
            .split_once("--seized-actuator N")
            .and_then(|(_, rest)| rest.split_once("friction "))
            .and_then(|(_, rest)| rest.split_once(" A can push"))
            .map(|(s, _)| {
                s.split(|c: char| !c.is_ascii_digit())
                    .filter(|w| !w.is_empty())
            })
            .map(|words| {
                words
                    .filter_map(|w| w.parse::<f64>().ok())
                    .collect::<Vec<_>>()
            })
            .expect("the README states the seized screw's friction");
        assert_eq!(said.len(), 3, "kN, times, A: {said:?}");
        assert_eq!(said[0] * 1000.0, SEIZED_SLIDER_N);
        assert!(
            (said[1] - times).abs() / times < 0.1,
            "README {}x, {times:.1}x",
            said[1]
        );
        assert_eq!(said[2], p.supply.current_limit_a);
    }

    #[test]
    fn wear_moves_the_kiss_point_later_and_the_force_lookup_with_it() {
        let mut a = ForceAidedActuator::new(
            ActuatorParams::default(),
            Variant::ForceAided,
            Diaphragm::Upward,
        );
        // The diaphragm table's clearance ends at 0.32764 mm of piston travel: with the
        // lever taken as straight, 0.32764e-3 m / (2 mm / 2 pi * 2.8674 / 23.1) =
        // 8.2937 rad, the force lookup's; the lever's geometry puts it at 8.2922.
        let new = a.true_kiss_angle_rad();
        assert!((new - 8.2922).abs() < 0.0005, "{new}");
        assert!((a.kiss_angle_rad() - 8.2937).abs() < 0.0005);
        let lookup_1000 = a.inner.angle_for_force(1000.0);
        a.set_lining_wear_mm(0.04);
        let worn = a.true_kiss_angle_rad();
        // 0.04 mm of piston travel: 0.04e-3 m / (2 mm / 2 pi * 2.8674 / 23.1) = 1.012 rad.
        assert!((worn - new - 1.012).abs() < 0.002, "{new} -> {worn}");
        // The force lookup follows the worn clutch: 1000 N that much later.
        let shift = a.inner.angle_for_force(1000.0) - lookup_1000;
        assert!((shift - 1.012).abs() < 0.002, "{shift}");
        // Pressed just short of the worn kiss point, the plates are apart.
        let dt = PHYSICS_STEP.as_secs_f64();
        for _ in 0..500 {
            a.step(dt, ActuatorCommand::Position(worn - 0.05));
        }
        assert!(a.state().normal_force_n < 1e-9, "{:?}", a.state());
        for _ in 0..500 {
            a.step(dt, ActuatorCommand::Position(worn + 0.2));
        }
        assert!(a.state().normal_force_n > 50.0, "{:?}", a.state());
    }

    #[test]
    fn force_set_points_are_interpolated_so_a_ramp_costs_no_current_pulses() {
        let smooth = clamp_mean_power_w(true);
        let staircase = clamp_mean_power_w(false);
        eprintln!(
            "mean |u i| over the clamp: {smooth:.2} W interpolated, {staircase:.2} W staircase"
        );
        assert!(smooth < 0.6 * staircase, "{smooth} W vs {staircase} W");
    }
}
