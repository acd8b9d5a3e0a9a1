//! The calibration: every number the strategy is tuned with, its unit and its reason.
use crate::schedule::Schedule;
use dct_vehicle::{ActuatorKind, Vehicle};
use std::time::Duration;

/// Calibration of the strategy. Every value: unit, and why.
#[derive(Debug, Clone)]
pub struct Calibration {
    /// Clutch torque per newton of normal force [Nm/N]: mu_kinetic * radius * surfaces
    /// of the vehicle profile's clutch.
    pub torque_per_newton: f64,
    /// Motor angle at which the plates touch [rad]: the vehicle profile's kiss point of
    /// the car's actuator kind.
    pub kiss_angle_rad: f64,
    /// Each clutch's kiss point as learned on the car [rad] (UDS 0x31 LearnKissPoints);
    /// `None`: `kiss_angle_rad`. See [`Calibration::kiss`].
    pub learned_kiss_rad: [Option<f64>; 2],
    /// Normal force that holds a closed clutch [N]: the paper's full-engagement force.
    pub hold_force_n: f64,
    /// Engine plus primary flywheel inertia [kg m^2] (Simscape DCT example), used to
    /// plan the inertia phase's extra clutch torque.
    pub engine_inertia: f64,
    /// Durations the paper reports for the 1 -> 2 upshift at 25 % throttle.
    pub fill_time: Duration,
    pub torque_time: Duration,
    pub inertia_time: Duration,
    pub end_time: Duration,
    /// Longest the fill may wait for the kiss point before the torque phase starts anyway.
    pub fill_timeout: Duration,
    /// Fill profile [rad]: the fill first aims this far beyond the kiss point, so the
    /// actuator's position loop runs at its current limit through the clearance instead
    /// of creeping into the target; 0 aims at the kiss point from the start.
    pub fill_boost_rad: f64,
    /// Fill profile [rad]: once the motor angle is within this of the kiss point, the
    /// target drops back to the kiss point and the position loop brakes the motor
    /// before the plates touch (the paper's negative current at the end of the fill).
    pub fill_brake_rad: f64,
    /// The fill is complete once the motor angle is within this of the kiss point [rad].
    pub fill_kiss_tol_rad: f64,
    /// Release the off-going clutch in position mode, its motor angle moving at a
    /// steady rate from where it is to the kiss point over the fill and torque phases,
    /// instead of ramping its force. For an actuator whose travel from the holding force
    /// to the kiss point is too long to cover in the fill with a force ramp (the
    /// force-aided actuator: 36 -> 8.3 rad): a force ramp makes its position loop run
    /// at the current limit and overshoot into the clearance, opening the off-going
    /// clutch before the on-coming one holds the engine (a torque hole and an engine
    /// flare). Its force stays above what it has to carry until the torque phase's end
    /// (more is harmless while the on-coming clutch slips: no tie-up).
    pub off_release_by_position: bool,
    /// How long that release takes from the start of the fill [s]: the fill plus the
    /// torque phase, less the off-going actuator's lag behind its ramp, so that the
    /// off-going clutch is open when the inertia phase starts.
    pub off_release_time: Duration,
    /// That release ends this far short of the kiss point [rad]: the position loop
    /// lags, and aiming at the kiss point itself leaves the plates touching (a few
    /// hundred newtons) when the inertia phase starts; at full throttle the off-going
    /// clutch then still holds the engine for a moment (torque on two gears).
    pub off_release_undershoot_rad: f64,
    /// Slip below which a clutch counts as synchronised [rpm].
    pub sync_slip_rpm: f64,
    /// Slip controller gain in the inertia phase and at launch [Nm per rpm].
    pub slip_gain: f64,
    /// Up and down lines over throttle and vehicle speed (`config/shift_schedule.toml`).
    pub schedule: Schedule,
    /// Gear times final drive for gears 1..6 and reverse [-], from the vehicle profile,
    /// to predict the engine speed in another gear from the current gear's.
    pub overall_ratio: [f64; 7],
    /// Highest engine speed a downshift may lead to [rpm]: 1000 rpm under the plant's
    /// 7000 rpm fuel cut-off, room for the flare of a power-on downshift.
    pub max_rpm_after_downshift: f64,
    /// Lowest engine speed an upshift may lead to [rpm]: below ~1100 rpm a 2 l engine
    /// lugs (full-load torque falls, the DMF nears its resonance).
    pub min_rpm_after_upshift: f64,
    /// In M, above this engine speed the TCU upshifts by itself [rpm], as DCTs do at
    /// the limiter: the plant's fuel cut at 7000 rpm drops the engine torque from full
    /// load to its drag in one step, and the car bucks (91.6 m/s^3 measured, held in
    /// 1st at full throttle). At 6800 the upshift's own flare still reached the cut-off
    /// (36 m/s^3); 6400 is just above D's full-throttle shift points (6342 measured).
    pub manual_max_rpm: f64,
    /// In a gear with no upshift left (reverse, 6th), the engine torque limit falls
    /// linearly from full at the first engine speed to zero at the second [rpm], so the
    /// engine settles under its cut-off instead of hitting it: reverse at full throttle
    /// met the 7000 rpm fuel cut at 54 km/h, the torque step swung the half shafts,
    /// they drove the engine to 7087 rpm past the 7050 rpm hard guard, and the guard
    /// opened and closed reverse's clutch (23 m/s^3, 92 W). From `manual_max_rpm`, where
    /// M upshifts for the same reason; 500 rpm at the 1500 rpm/s reverse rises at full
    /// throttle is a 0.33 s time constant, 130 Nm falling at about 390 Nm/s at first.
    pub no_upshift_rev_limit_rpm: (f64, f64),
    /// In M, below this engine speed the TCU downshifts by itself [rpm] (lug guard).
    pub manual_min_rpm: f64,
    /// A coast downshift is skipped when the engine would turn slower than this in the
    /// lower gear [rpm]: braking hard, it would end near the stall guard; the clutch
    /// opens at the stall guard instead and the TCU restarts from 1st.
    pub coast_down_min_rpm: f64,
    /// Throttle above which a downshift is a power-on one (inertia phase first) [%].
    pub power_downshift_throttle_pct: f64,
    /// Share of the upshift's inertia torque (what slows the engine down to the new
    /// gear's speed) taken off the engine by a torque limit during the inertia phase
    /// [-]: the on-coming clutch then carries about the engine torque of before the
    /// shift instead of that plus the inertia torque, so the output torque does not
    /// rise into the synchronisation (the usual torque hump and its jerk).
    pub upshift_torque_reduction: f64,
    /// Planned inertia phase of a downshift [s]: the engine speeds up by a few hundred
    /// rpm, a shorter plan than the upshift's (a kick-down should feel prompt).
    pub down_inertia_time: Duration,
    /// The idle shaft holds the gear below once the speed is in the lowest part of
    /// the band between the down and the up line of the current gear (this fraction),
    /// the gear above otherwise.
    pub preselect_down_fraction: f64,
    /// Engine speed the launch aims for at 0 and 100 % throttle [rpm].
    pub launch_rpm: (f64, f64),
    /// Clutch torque that makes the car creep with the brake released [Nm].
    pub creep_torque_nm: f64,
    /// Engine speed below which the clutch opens to avoid a stall [rpm].
    pub stall_guard_rpm: f64,
    /// How long a closed clutch takes to open [s]: the stall guard opens that much
    /// earlier when the engine speed is falling (braking hard), so the engine is not
    /// dragged far under the guard while the actuator travels back (the force-aided
    /// actuator needs about 0.12 s from its holding force to the kiss point).
    pub stall_release_s: f64,
    /// The same while the brake is pressed [s]: the engine's speed then falls faster
    /// as the car stops than its filtered rate shows (at 0.15 s a 59 % brake from 25
    /// km/h stalled the engine, at 296 rpm). Not always: at 0.3 s the creep's own
    /// 40 rpm dip at drive-off tripped the guard.
    pub stall_release_braking_s: f64,
    /// Normal force above which a clutch counts as still closed [N]: the force a
    /// released clutch has left at its kiss point is far below 50 N.
    pub interlock_force_n: f64,
    /// Highest vehicle speed at which reverse may be engaged [km/h]: walking speed.
    pub reverse_max_kmh: f64,
    /// Throttle below which the driver counts as off the pedal [-, share 0..1]: the
    /// stall guard and creep act, and the launch clutch does not lock; 1 %, so a
    /// pedal resting at its stop still counts as released.
    pub pedal_off_frac: f64,
    /// Brake pedal above which the car does not creep [%]: any press of the brake
    /// beyond 1 % stops the creep torque (the driver wants to stand).
    pub creep_brake_pct: f64,
    /// The launch clutch locks only once the car rolls faster than this [km/h]: a
    /// small slip at a standstill is no synchronisation to clamp on.
    pub lock_min_kmh: f64,
    /// Rolling radius of the tyres [m]: the paper car's (0.312 m, as the plant's), so
    /// `DCT_VehicleSpeed` gives a gear's engine speed (5193 rpm in 1st at 40.2 km/h in
    /// a dct-sim run, 5208 from this) where the shafts' own speeds swing.
    pub tyre_radius_m: f64,
    /// In 1st with the pedal released, a locked clutch goes back to slip control below
    /// the stall guard plus this [rpm], so the car creeps on instead of the guard
    /// opening the clutch.
    pub unlock_margin_rpm: f64,
    /// Time constant of the engine speed's rate filter [s]: `ENG_Speed` is
    /// fine-grained, but one cycle's difference jumps when a clutch grabs.
    pub rpm_rate_filter_s: f64,
    /// Hysteresis around `preselect_down_fraction` [-, share of the band], so the
    /// synchroniser does not hunt between the gear below and the gear above.
    pub preselect_hysteresis: f64,
    /// Narrowest band between the down and the up line the preselection divides by
    /// [km/h]: keeps the share finite where the lines meet.
    pub preselect_min_band_kmh: f64,
    /// The fill extrapolates the motor angle over at most this status age [s]: two
    /// 10 ms `ACTn_Status` cycles; an older status (a lost frame) is not
    /// extrapolated further.
    pub motor_age_max: Duration,
    /// A power-on downshift's on-coming clutch waits this many `fill_kiss_tol_rad`
    /// short of the kiss point [-] through its fill and inertia phase: touching, it
    /// would drag the engine on a second gear.
    pub power_down_wait_tols: f64,
    /// Upshift fill: the off-going force comes down to this times what the engine
    /// torque needs [-]: just above it, so the clutch still holds but can let go.
    pub up_off_margin: f64,
    /// Downshift fill: the off-going force comes down to this times what it carries
    /// [-]: just above it, so it can slip when the inertia phase starts.
    pub down_off_margin: f64,
    /// Downshift fill: the off-going force stays above this many `interlock_force_n`
    /// [-], so a near-zero engine torque does not open the clutch before the hand-over.
    pub down_off_floor_factor: f64,
    /// An inertia phase ends after this many times its planned duration even when
    /// the slip has not synchronised [-], so a shift never hangs.
    pub inertia_timeout_factor: u32,
    /// A rolling engagement brings the engine to its gear's speed at no more than this
    /// average rate [rpm/s]: 7000 -> 4300 rpm (revved in N, back to D in 2nd at 45
    /// km/h) takes 1.35 s; the clutch's extra torque for it peaks at J * rate * pi / 2
    /// = 66 Nm (0.2 kg m^2) and rises at 150 Nm/s, 2.7 m/s^3 of jerk through 2nd. At
    /// 3000 rpm/s the measured peak was 13 m/s^3, over the 10 m/s^3 bound.
    pub engage_slip_rate_rpm_s: f64,
    /// Selecting N (or P, or a refused R) while a clutch carries torque releases it
    /// over this time, its force ramped linearly from what carries the engine torque:
    /// at full load in 1st (3000 Nm at the half shafts, a 1600 kg car on 0.312 m
    /// tyres: 6 m/s^2) that is 6 m/s^3 before the driveline's own oscillation (0.7 s
    /// measured 14.7 m/s^3 after the 10 Hz comfort filter, 0.6 s from the holding
    /// force 16.8).
    pub neutral_release_time: Duration,
    /// During that release the engine torque limit falls linearly from full at the
    /// first engine speed to zero at the second [rpm], below the 7000 rpm cut-off and
    /// the 7050 rpm hard guard: 180 Nm over 800 rpm, with the engine rising 1400
    /// rpm/s locked in 1st, falls at 315 Nm/s (about 10 m/s^3 through 1st).
    pub release_rev_limit_rpm: (f64, f64),
    /// The fastest that limit falls [Nm/s]: through 1st (overall 15.2, 1600 kg,
    /// 0.312 m tyres) 600 Nm/s is 18 m/s^3.
    pub release_torque_rate_nm_s: f64,
    /// A slipping clutch's release starts at this times the force that carries the
    /// engine torque [-]: under it, so the engine does not slow into a lock.
    pub slipping_release_margin: f64,
    /// A release whose clutch carries less than `full_release_share` of the holding
    /// force takes that much less of `neutral_release_time`, and at least
    /// `min_release_share` of it [-]: 15 Nm of creep (0.064 of 234 Nm) goes in 0.21 s;
    /// 70 Nm and more take the whole second, as before.
    pub full_release_share: f64,
    pub min_release_share: f64,
    /// While a rolling engagement's plan needs no clutch torque (the engine slows down
    /// by itself), the plates touch with this force [N]: 1.6 Nm at 0.078 Nm/N. A force
    /// target of 0 retracts the force-aided actuator through its clearance, and the
    /// next demand has to travel it again (measured: 22 m/s^3 of jerk).
    pub touch_force_n: f64,
    /// Slip feedback gain of a rolling engagement [Nm per rpm], a third of the shifts':
    /// its slip is measured against the input shaft, which shakes with the half shafts
    /// after the drive comes back (±200 rpm in 1st at full throttle), and the shifts'
    /// 0.3 Nm/rpm fed that back into the clutch (22 m/s^3 of jerk measured).
    pub engage_slip_gain: f64,
    /// Shortest slip plan of a rolling engagement: the power-on downshift's.
    pub engage_min_time: Duration,
    /// In a rolling engagement the engine torque limit rises at this rate [Nm/s] from
    /// what the clutch carried: the drive comes back as a ramp. 150 Nm/s through 1st
    /// (overall 15.2, a 1600 kg car on 0.312 m tyres) is 4.6 m/s^3 of jerk, leaving
    /// room under the 10 m/s^3 bound for the slip plan's own (250 Nm/s measured 13
    /// m/s^3 with both).
    pub engage_torque_rate_nm_s: f64,
    /// Below this road speed the car counts as stopped [km/h]: two steps of
    /// `DCT_VehicleSpeed` (0.25 km/h each).
    pub stopped_kmh: f64,
    /// A launch counts as from a revved engine when the engine turns this much faster
    /// than the launch's target [rpm]: more than a floored pedal's flare in a normal
    /// launch (the full-throttle launch flares 300 rpm over its 3500 rpm target).
    pub revved_margin_rpm: f64,
    /// The rate [Nm/s] its clutch torque may rise at: through 1st (overall 15.2, 1600
    /// kg, 0.312 m tyres) at most 18 m/s^3 of jerk; measured 10.5 m/s^3 (P at full
    /// throttle, then D), where the full clamp at once gave 130.
    pub revved_launch_rate_nm_s: f64,
    /// How far the command may run ahead of the carried torque, in time at that rate:
    /// two TCU cycles, the lag of the status it is measured from.
    pub revved_launch_lead: Duration,
    /// A revved launch ends when the engine has come down to this much above the
    /// launch's target [rpm]: the launch's own slip gain (0.3 Nm/rpm) then adds 15 Nm.
    pub revved_near_rpm: f64,
    /// Time constant of a revved launch's approach to its target engine speed: the
    /// clutch carries the engine torque plus J * (w - w_target) / tau. 0.3 s brings
    /// 7000 rpm to a 3500 rpm target with 244 Nm of extra torque at the start, falling
    /// as the engine arrives.
    pub revved_approach: Duration,
    /// Time constant of a limited launch's slip as it closes: the clutch torque
    /// comes to T_e - J * a_in plus J * slip / tau, so the engine meets the input
    /// shaft without a torque step at the lock.
    pub sync_approach: Duration,
    /// And it closes at least this fast [rpm/s], so the lock comes before the next
    /// upshift: the exponential alone took 0.64 s from 250 rpm to the lock, and the
    /// 1 -> 2 upshift began from a slipping clutch (30 m/s^3 at 60 % throttle). The
    /// step at the lock is J times it: 0.2 kg m^2 at 500 rpm/s is 10 Nm.
    pub sync_min_rate_rpm_s: f64,
    /// A launch is rate-limited when, as it begins, the engine will pass its target
    /// within this time at its present rate.
    pub launch_look_ahead: Duration,
    /// How far a limited launch's command may run ahead of (or behind) what its
    /// clutch carries [Nm]: three TCU cycles at `revved_launch_rate_nm_s`, so the
    /// plates close their clearance without waiting, and touch with at most this.
    pub launch_max_lead_nm: f64,
    /// The engine's peak torque [Nm] (the 2 l engine of the plant's full-load curve):
    /// above it the rising limit no longer limits and is dropped.
    pub engine_full_load_nm: f64,
    /// Hard over-rev guard [rpm]: a clutch whose shaft turns faster is opened, whatever
    /// the strategy commands. The engine reaches its 7000 rpm fuel cut-off by itself
    /// and overshoots it by a few rpm; only the wheels can drive it beyond 7050.
    pub over_rev_guard_rpm: f64,
    /// Hard under-rev guard [rpm]: below this engine speed every clutch is opened. Under
    /// the strategy's 700 rpm stall guard, above the engine's 300 rpm stall speed.
    pub under_rev_guard_rpm: f64,
    /// A downshift's torque phase waits at most this many `torque_time` for the
    /// off-going clutch to let go [-], then ends anyway.
    pub down_torque_timeout_factor: u32,
}

impl Calibration {
    /// The calibration for the paper plant's force-aided lever actuators (the `plant`
    /// binary's default model) in the built-in vehicle; the reasons for each value are
    /// in `dct_sim::paper::paper_calibration`.
    pub fn force_aided() -> Self {
        Calibration::for_vehicle(&Vehicle::builtin(), ActuatorKind::ForceAided)
    }

    /// The calibration for `vehicle` with actuators of `kind`: the vehicle's values
    /// (ratios, clutch, kiss point) and this kind's tuning.
    pub fn for_vehicle(vehicle: &Vehicle, kind: ActuatorKind) -> Self {
        let base = Calibration::simple_tuning(vehicle);
        match kind {
            ActuatorKind::Simple => base,
            ActuatorKind::ForceAided => Calibration::force_aided_tuning(vehicle, base),
        }
    }

    fn force_aided_tuning(vehicle: &Vehicle, base: Calibration) -> Self {
        Calibration {
            kiss_angle_rad: vehicle.actuator(ActuatorKind::ForceAided).kiss_angle_rad,
            fill_boost_rad: 3.0,
            fill_brake_rad: 4.7,
            inertia_time: Duration::from_millis(700),
            end_time: Duration::from_millis(300),
            off_release_by_position: true,
            off_release_time: Duration::from_millis(240),
            off_release_undershoot_rad: 1.0,
            ..base
        }
    }
}

impl Default for Calibration {
    /// The calibration for the simple actuators in the built-in vehicle.
    fn default() -> Self {
        Calibration::for_vehicle(&Vehicle::builtin(), ActuatorKind::Simple)
    }
}

impl Calibration {
    fn simple_tuning(vehicle: &Vehicle) -> Self {
        Calibration {
            torque_per_newton: vehicle.clutch_torque_per_newton(),
            kiss_angle_rad: vehicle.actuator(ActuatorKind::Simple).kiss_angle_rad,
            learned_kiss_rad: [None; 2],
            hold_force_n: 3000.0,
            engine_inertia: 0.2,
            fill_time: Duration::from_millis(100),
            torque_time: Duration::from_millis(200),
            inertia_time: Duration::from_millis(600),
            end_time: Duration::from_millis(100),
            fill_timeout: Duration::from_millis(150),
            // The simple actuator (a first-order lag) needs no profile.
            fill_boost_rad: 0.0,
            fill_brake_rad: 0.0,
            fill_kiss_tol_rad: 0.3,
            off_release_by_position: false,
            off_release_time: Duration::from_millis(300),
            off_release_undershoot_rad: 0.0,
            sync_slip_rpm: 40.0,
            slip_gain: 0.3,
            schedule: Schedule::builtin(),
            overall_ratio: std::array::from_fn(|i| vehicle.overall_ratio(i)),
            max_rpm_after_downshift: 6000.0,
            min_rpm_after_upshift: 1100.0,
            manual_max_rpm: 6400.0,
            no_upshift_rev_limit_rpm: (6400.0, 6900.0),
            manual_min_rpm: 1000.0,
            power_downshift_throttle_pct: 5.0,
            coast_down_min_rpm: 1200.0,
            upshift_torque_reduction: 1.0,
            down_inertia_time: Duration::from_millis(400),
            preselect_down_fraction: 0.3,
            launch_rpm: (1100.0, 3500.0),
            creep_torque_nm: 15.0,
            stall_guard_rpm: 700.0,
            stall_release_s: 0.15,
            stall_release_braking_s: 0.3,
            reverse_max_kmh: 5.0,
            interlock_force_n: 50.0,
            pedal_off_frac: 0.01,
            creep_brake_pct: 1.0,
            lock_min_kmh: 2.0,
            tyre_radius_m: 0.312,
            unlock_margin_rpm: 150.0,
            rpm_rate_filter_s: 0.05,
            preselect_hysteresis: 0.05,
            preselect_min_band_kmh: 1.0,
            motor_age_max: Duration::from_millis(20),
            power_down_wait_tols: 2.0,
            up_off_margin: 1.2,
            down_off_margin: 1.1,
            down_off_floor_factor: 2.0,
            inertia_timeout_factor: 2,
            down_torque_timeout_factor: 2,
            neutral_release_time: Duration::from_millis(1000),
            release_rev_limit_rpm: (6000.0, 6800.0),
            release_torque_rate_nm_s: 600.0,
            slipping_release_margin: 0.9,
            full_release_share: 0.3,
            min_release_share: 0.1,
            touch_force_n: 20.0,
            engage_slip_gain: 0.1,
            engage_slip_rate_rpm_s: 2000.0,
            engage_min_time: Duration::from_millis(800),
            engage_torque_rate_nm_s: 150.0,
            engine_full_load_nm: 250.0,
            stopped_kmh: 0.5,
            revved_margin_rpm: 800.0,
            revved_launch_rate_nm_s: 600.0,
            revved_launch_lead: Duration::from_millis(20),
            revved_near_rpm: 50.0,
            revved_approach: Duration::from_millis(300),
            sync_approach: Duration::from_millis(350),
            sync_min_rate_rpm_s: 500.0,
            launch_look_ahead: Duration::from_millis(200),
            launch_max_lead_nm: 40.0,
            over_rev_guard_rpm: 7050.0,
            under_rev_guard_rpm: 500.0,
        }
    }
}

impl Calibration {
    /// The kiss point clutch `k` (0 odd, 1 even) aims at [rad]: what was learned on
    /// it, else the calibration's.
    pub fn kiss(&self, k: usize) -> f64 {
        self.learned_kiss_rad
            .get(k)
            .copied()
            .flatten()
            .unwrap_or(self.kiss_angle_rad)
    }

    /// Normal force [N] that lets a clutch carry `torque_nm`, within what the
    /// actuator can hold.
    pub fn force_for(&self, torque_nm: f64) -> f64 {
        (torque_nm / self.torque_per_newton).clamp(0.0, self.hold_force_n)
    }

    /// Engine speed [rpm] in forward gear `g` at `vehicle_kmh` over ground (0 for no
    /// gear): smooth where the shafts' speeds swing with the half shafts' shuffle.
    pub fn engine_rpm_at_road_speed(&self, vehicle_kmh: f64, g: u8) -> f64 {
        let wheel_rpm = vehicle_kmh / 3.6 / self.tyre_radius_m * 60.0 / std::f64::consts::TAU;
        self.engine_rpm_in(g, wheel_rpm)
    }

    /// Engine speed [rpm] in forward gear `g` with the final drive's output at
    /// `output_rpm` (0 for no gear).
    pub fn engine_rpm_in(&self, g: u8, output_rpm: f64) -> f64 {
        usize::from(g)
            .checked_sub(1)
            .and_then(|k| self.overall_ratio.get(k))
            .map_or(0.0, |r| output_rpm * r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_force_for_a_torque_is_limited_to_the_holding_force() {
        let cal = Calibration::default();
        // 0.30 * 0.13 m * 2 surfaces = 0.078 Nm/N.
        assert!((cal.force_for(78.0) - 1000.0).abs() < 1e-9);
        assert_eq!(cal.force_for(-10.0), 0.0);
        assert_eq!(cal.force_for(1000.0), 3000.0);
    }

    #[test]
    fn the_force_aided_calibration_changes_only_the_actuator_values() {
        let (d, f) = (Calibration::default(), Calibration::force_aided());
        let v = Vehicle::builtin();
        assert_eq!(
            (d.kiss_angle_rad, f.kiss_angle_rad),
            (
                v.actuator(ActuatorKind::Simple).kiss_angle_rad,
                v.actuator(ActuatorKind::ForceAided).kiss_angle_rad
            )
        );
        assert!(f.kiss_angle_rad > d.kiss_angle_rad);
        assert_eq!(f.fill_boost_rad, 3.0);
        assert_eq!(f.inertia_time, Duration::from_millis(700));
        assert!(f.off_release_by_position && !d.off_release_by_position);
        assert_eq!(f.hold_force_n, d.hold_force_n);
        assert_eq!(f.fill_time, d.fill_time);
        assert_eq!(f.up_off_margin, d.up_off_margin);
    }

    #[test]
    fn the_tuning_defaults_are_the_values_the_baseline_was_captured_with() {
        let c = Calibration::default();
        assert_eq!((c.pedal_off_frac, c.creep_brake_pct), (0.01, 1.0));
        assert_eq!((c.lock_min_kmh, c.unlock_margin_rpm), (2.0, 150.0));
        assert_eq!(c.rpm_rate_filter_s, 0.05);
        assert_eq!(
            (c.preselect_hysteresis, c.preselect_min_band_kmh),
            (0.05, 1.0)
        );
        assert_eq!(c.motor_age_max, Duration::from_millis(20));
        assert_eq!(c.power_down_wait_tols, 2.0);
        assert_eq!((c.up_off_margin, c.down_off_margin), (1.2, 1.1));
        assert_eq!(c.down_off_floor_factor, 2.0);
        assert_eq!(
            (c.inertia_timeout_factor, c.down_torque_timeout_factor),
            (2, 2)
        );
    }
}
