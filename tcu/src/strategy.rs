//! The shift strategy as a pure function of what the TCU knows: no frames, no time source.
//!
//! Clutch 1 drives the odd gears, clutch 2 the even gears and reverse. A shift hands
//! the torque from the off-going to the on-coming clutch in four phases, as in the
//! paper (Liu et al. 2017, section "Clutch-to-clutch upshift control strategy"):
//! - **Fill**: the on-coming actuator is driven in position mode to the kiss point;
//! - **Torque**: the on-coming force ramps up to carry the engine torque while the
//!   off-going force ramps to zero: torque moves from one gear to the other;
//! - **Inertia**: the on-coming clutch slips the engine down to the new gear's speed
//!   along a planned slip trajectory;
//! - **End**: the on-coming clutch is clamped to its holding force; the off-going
//!   shaft is free to preselect the next gear.
//!
//! Downshifts run the same phases in the order the torque flow needs:
//! - **power-on** (throttle pressed; kick-down): Fill, then **Inertia first** (the
//!   off-going clutch slips and lets the engine speed up to the lower gear's speed
//!   along a planned trajectory), then Torque (hand-over), End;
//! - **coast** (throttle released, the wheels drag the engine): Fill, Torque (the
//!   on-coming clutch takes over the drag torque), Inertia (it pulls the engine up
//!   to the lower gear's speed), End.
//!
//! In M the schedule is off: Up and Down requests (`DRV_ShiftRequest`) are taken when
//! the engine speed after the shift stays inside its band, and refused with a reason
//! otherwise ([`Refusal`]); only a lugging engine still downshifts by itself.
use crate::schedule::Schedule;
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

/// Shift phase (DBC `TCU_ShiftPhase`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Phase {
    #[default]
    Idle,
    Fill,
    Torque,
    Inertia,
    End,
}

impl Phase {
    pub fn raw(self) -> u8 {
        match self {
            Phase::Idle => 0,
            Phase::Fill => 1,
            Phase::Torque => 2,
            Phase::Inertia => 3,
            Phase::End => 4,
        }
    }
}

/// Paddle request (DBC `DRV_ShiftRequest`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ShiftRequest {
    #[default]
    None,
    Up,
    Down,
}

/// Why a manual request was refused (DBC `TCU_ShiftRefused`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Refusal {
    #[default]
    None,
    /// The engine would exceed its highest speed after the downshift.
    OverRev,
    /// The engine would drop below its lowest pulling speed after the upshift.
    Lug,
    /// Requests are honoured in M only.
    NotInManual,
    /// A shift is running; one request at a time.
    ShiftInProgress,
    /// No gear above 6th or below 1st (or none engaged).
    NoGear,
}

impl Refusal {
    pub fn raw(self) -> u8 {
        match self {
            Refusal::None => 0,
            Refusal::OverRev => 1,
            Refusal::Lug => 2,
            Refusal::NotInManual => 3,
            Refusal::ShiftInProgress => 4,
            Refusal::NoGear => 5,
        }
    }
}

/// Which way the torque flows through a shift (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Up,
    PowerDown,
    CoastDown,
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

/// Calibration of the strategy. Every value: unit, and why.
#[derive(Debug, Clone)]
pub struct Calibration {
    /// Clutch torque per newton of normal force [Nm/N]: mu * R_eff * z = 0.30 * 0.13 m * 2
    /// surfaces (friction 0.30 and radius 130 mm from the Simscape DCT example; one
    /// plate per clutch, two surfaces).
    pub torque_per_newton: f64,
    /// Motor angle at which the plates touch [rad]: the plant's actuator kiss point.
    pub kiss_angle_rad: f64,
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
    /// Gear times final drive for gears 1..6 and reverse [-]: the paper plant's 6DCT250
    /// ratios on its two final drives (3.89 for 1, 2, 5, 6; 4.35 for 3, 4, R), to
    /// predict the engine speed in another gear from the current gear's.
    pub overall_ratio: [f64; 7],
    /// Highest engine speed a downshift may lead to [rpm]: 1000 rpm under the plant's
    /// 7000 rpm fuel cut-off, room for the flare of a power-on downshift.
    pub max_rpm_after_downshift: f64,
    /// Lowest engine speed an upshift may lead to [rpm]: below ~1100 rpm a 2 l engine
    /// lugs (full-load torque falls, the DMF nears its resonance).
    pub min_rpm_after_upshift: f64,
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
    /// Normal force above which a clutch counts as still closed [N]: the force a
    /// released clutch has left at its kiss point is far below 50 N.
    pub interlock_force_n: f64,
    /// Highest vehicle speed at which reverse may be engaged [km/h]: walking speed.
    pub reverse_max_kmh: f64,
}

/// Motor angle at which the force-aided actuator's plates touch [rad]: its force
/// lookup leaves zero there (dct-actuator with the default parameters, upward
/// diaphragm; `sim/tests/paper_upshift.rs` checks it against the model).
pub const FORCE_AIDED_KISS_RAD: f64 = 8.29;

impl Calibration {
    /// The calibration for the paper plant's force-aided lever actuators (the `plant`
    /// binary's default model); the reasons for each value are in
    /// `dct_sim::paper::paper_calibration`, which uses it.
    pub fn force_aided() -> Self {
        Calibration {
            kiss_angle_rad: FORCE_AIDED_KISS_RAD,
            fill_boost_rad: 3.0,
            fill_brake_rad: 4.7,
            inertia_time: Duration::from_millis(700),
            end_time: Duration::from_millis(300),
            off_release_by_position: true,
            off_release_time: Duration::from_millis(240),
            off_release_undershoot_rad: 1.0,
            ..Calibration::default()
        }
    }
}

impl Default for Calibration {
    fn default() -> Self {
        Calibration {
            torque_per_newton: 0.30 * 0.13 * 2.0,
            kiss_angle_rad: 8.0,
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
            overall_ratio: [
                3.917 * 3.89,
                2.429 * 3.89,
                1.436 * 4.35,
                1.021 * 4.35,
                0.867 * 3.89,
                0.702 * 3.89,
                3.508 * 4.35,
            ],
            max_rpm_after_downshift: 6000.0,
            min_rpm_after_upshift: 1100.0,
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
            reverse_max_kmh: 5.0,
            interlock_force_n: 50.0,
        }
    }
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
    /// Gears the synchronisers have engaged (0 = none) on the odd and the even shaft.
    pub engaged: [Gear; 2],
    pub motor_angle_rad: [f64; 2],
    /// Motor speeds [rad/s] and how old the `ACTn_Status` they came from is: the fill
    /// extrapolates the angle to now, so its braking point does not depend on where
    /// the plant's status falls within the TCU's cycle.
    pub motor_speed_rad_s: [f64; 2],
    pub motor_age: [Duration; 2],
    pub normal_force_n: [f64; 2],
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

#[derive(Debug, Clone, Copy)]
struct Shift {
    from: Gear,
    to: Gear,
    kind: Kind,
    phase: Phase,
    phase_start: Duration,
    /// Off-going force at the start of the torque phase [N].
    off_force0: f64,
    /// Slip at the start of the inertia phase [rpm].
    slip0: f64,
    /// Engine torque at the start of the inertia phase [Nm].
    te0: f64,
    /// The fill has dropped its target back from the boost to the kiss point.
    braking: bool,
    /// When the shift started (the fill) and the off-going motor angle then [rad].
    start: Duration,
    off_angle0: f64,
}

/// The strategy's state.
#[derive(Debug, Clone, Default)]
pub struct Strategy {
    cal: Calibration,
    /// Gear whose clutch carries (or is about to carry) the torque.
    gear: Gear,
    /// True once the launch clutch is locked (no more slip control).
    locked: bool,
    shift: Option<Shift>,
    out: Outputs,
    /// The request seen in the previous step (for the rising edge).
    last_request: ShiftRequest,
    /// A manual request accepted and waiting for its gear to be preselected.
    manual_target: Option<Gear>,
    /// The idle shaft holds the gear below (else the gear above).
    pre_down: bool,
    /// Engine speed and when it was seen, and its filtered rate of change [rpm/s].
    last_rpm: Option<(Duration, f64)>,
    rpm_rate: f64,
}

fn rpm_to_torque_ramp(t: Duration, total: Duration) -> f64 {
    if total.is_zero() {
        1.0
    } else {
        (t.as_secs_f64() / total.as_secs_f64()).clamp(0.0, 1.0)
    }
}

impl Strategy {
    pub fn new(cal: Calibration) -> Self {
        Strategy {
            cal,
            ..Default::default()
        }
    }

    pub fn calibration(&self) -> &Calibration {
        &self.cal
    }

    pub fn outputs(&self) -> &Outputs {
        &self.out
    }

    fn force_for(&self, torque_nm: f64) -> f64 {
        (torque_nm / self.cal.torque_per_newton).clamp(0.0, self.cal.hold_force_n)
    }

    /// One control step at `now` (called every TCU cycle).
    pub fn step(&mut self, now: Duration, i: &Inputs) -> Outputs {
        let frac = (i.throttle_pct / 100.0).clamp(0.0, 1.0);
        let request = (i.shift_request != ShiftRequest::None
            && i.shift_request != self.last_request)
            .then_some(i.shift_request);
        self.last_request = i.shift_request;
        if let Some((t0, r0)) = self.last_rpm {
            let dt = now.saturating_sub(t0).as_secs_f64();
            if dt > 0.0 {
                // First-order filter, 50 ms: ENG_Speed is fine-grained, but one cycle's
                // difference jumps when a clutch grabs.
                let a = (dt / 0.05).min(1.0);
                self.rpm_rate += a * ((i.engine_rpm - r0) / dt - self.rpm_rate);
            }
        }
        self.last_rpm = Some((now, i.engine_rpm));
        let mut refused = self.out.refused;
        if i.selector != Selector::M {
            self.manual_target = None;
            if request.is_some() {
                refused = Refusal::NotInManual;
            }
        }
        self.out.refused = refused;
        self.out.torque_limit_nm = None;
        self.step_selector(now, i, frac, request);
        self.out
    }

    fn step_selector(
        &mut self,
        now: Duration,
        i: &Inputs,
        frac: f64,
        request: Option<ShiftRequest>,
    ) {
        let refused = self.out.refused;
        match i.selector {
            Selector::P | Selector::N => {
                self.shift = None;
                self.gear = NEUTRAL;
                self.locked = false;
                self.out = Outputs {
                    preselect: [1, 2],
                    ..Outputs::default()
                };
                if i.selector == Selector::P {
                    self.out.preselect = [0, 0];
                }
                self.out.refused = refused;
                return;
            }
            Selector::R if self.gear != REVERSE && i.vehicle_kmh > self.cal.reverse_max_kmh => {
                // Reverse is refused while the car rolls faster than walking speed:
                // neutral (both clutches open) until it has slowed down.
                self.shift = None;
                self.gear = NEUTRAL;
                self.locked = false;
                self.out = Outputs {
                    preselect: [1, 0],
                    refused,
                    ..Outputs::default()
                };
                return;
            }
            Selector::R => {
                if self.gear != REVERSE {
                    self.shift = None;
                    self.gear = REVERSE;
                    self.locked = false;
                }
            }
            Selector::D | Selector::M => {
                if self.gear == NEUTRAL || self.gear == REVERSE {
                    self.gear = 1;
                    self.locked = false;
                    self.shift = None;
                }
            }
        }
        if !i.plant_ok {
            // Safe state: the clutches are normally open, so opening both is safe
            // whatever the plant does; the launch logic restarts when it is back.
            self.out.clutch = [ClutchCmd::Open; 2];
            self.shift = None;
            self.locked = false;
            self.out.gear_target = self.gear;
            self.out.gear_actual = self.gear;
            self.out.phase = Phase::Idle;
            if request.is_some() {
                self.out.refused = Refusal::NoGear;
            }
            return;
        }
        if let (Selector::M, Some(r)) = (i.selector, request) {
            self.out.refused = self.manual_request(i, r);
        }

        if let Some(s) = self.shift {
            self.step_shift(now, i, s);
        } else {
            self.step_drive(now, i, frac);
        }
        self.out.gear_actual = self.shift.map_or(self.gear, |s| s.from);
        self.out.gear_target = self.shift.map_or(self.gear, |s| s.to);
        self.out.phase = self.shift.map_or(Phase::Idle, |s| s.phase);
    }

    /// Engine speed [rpm] in gear `to` at the current road speed, from the speed of
    /// the current gear's input shaft.
    fn rpm_in(&self, i: &Inputs, to: Gear) -> f64 {
        let (Some(k), Some(from), Some(to)) = (
            clutch_of(self.gear),
            usize::from(self.gear).checked_sub(1),
            usize::from(to).checked_sub(1),
        ) else {
            return 0.0;
        };
        let r = &self.cal.overall_ratio;
        match (r.get(from), r.get(to)) {
            (Some(a), Some(b)) if *a > 0.0 => i.input_rpm[k] * b / a,
            _ => 0.0,
        }
    }

    /// A manual Up or Down request in M: accepted (the target is preselected and the
    /// shift starts once its synchroniser is in) or refused with the reason.
    fn manual_request(&mut self, i: &Inputs, r: ShiftRequest) -> Refusal {
        if self.shift.is_some() || self.manual_target.is_some() {
            return Refusal::ShiftInProgress;
        }
        let g = self.gear;
        let to = match r {
            ShiftRequest::Up => g + 1,
            ShiftRequest::Down => g.saturating_sub(1),
            ShiftRequest::None => return self.out.refused,
        };
        if !(1..=6).contains(&g) || !(1..=6).contains(&to) {
            return Refusal::NoGear;
        }
        let rpm = self.rpm_in(i, to);
        if to > g && rpm < self.cal.min_rpm_after_upshift {
            return Refusal::Lug;
        }
        if to < g && rpm > self.cal.max_rpm_after_downshift {
            return Refusal::OverRev;
        }
        self.manual_target = Some(to);
        Refusal::None
    }

    /// The gear the TCU wants next: the schedule's in D (an over-revving downshift is
    /// never due), the accepted request or the lug guard's in M.
    fn due(&self, i: &Inputs, frac: f64) -> Option<Gear> {
        let g = self.gear;
        if !(1..=6).contains(&g) {
            return None;
        }
        let down_ok = |to: Gear| self.rpm_in(i, to) <= self.cal.max_rpm_after_downshift;
        if i.selector == Selector::M {
            if self.manual_target.is_some() {
                return self.manual_target;
            }
            let lugging = g > 1 && self.locked && i.engine_rpm < self.cal.manual_min_rpm;
            return (lugging && down_ok(g - 1)).then(|| g - 1);
        }
        let sch = &self.cal.schedule;
        if sch.up_at(g, frac).is_some_and(|up| i.vehicle_kmh > up) {
            return Some(g + 1);
        }
        let coast = i.throttle_pct <= self.cal.power_downshift_throttle_pct;
        if sch.down_at(g, frac).is_some_and(|d| i.vehicle_kmh < d)
            && down_ok(g - 1)
            && !(coast && self.rpm_in(i, g - 1) < self.cal.coast_down_min_rpm)
        {
            return Some(g - 1);
        }
        None
    }

    /// What the idle shaft should hold next to `gear` (forward gears).
    fn preselect_next(&mut self, i: &Inputs, frac: f64) -> Gear {
        let g = self.gear;
        if let Some(t) = self.due(i, frac) {
            return t;
        }
        let sch = &self.cal.schedule;
        let (Some(up), Some(down)) = (sch.up_at(g, frac), sch.down_at(g, frac)) else {
            return if g <= 1 { 2 } else { g - 1 };
        };
        // Where the speed sits between the lines, with a little hysteresis so the
        // synchroniser does not hunt.
        let p = (i.vehicle_kmh - down) / (up - down).max(1.0);
        let f = self.cal.preselect_down_fraction;
        if self.pre_down && p > f + 0.05 {
            self.pre_down = false;
        } else if !self.pre_down && p < f - 0.05 {
            self.pre_down = true;
        }
        if self.pre_down {
            g - 1
        } else {
            g + 1
        }
    }

    /// No shift in progress: launch, creep, hold, and decide on the next shift.
    fn step_drive(&mut self, now: Duration, i: &Inputs, frac: f64) {
        let slow = self
            .cal
            .schedule
            .down_at(2, 0.0)
            .is_some_and(|v| i.vehicle_kmh < v);
        if !self.locked && (2..=6).contains(&self.gear) && slow {
            // Rolling slowly with the clutch released (the stall guard let go): start
            // again from 1st, as from a standstill.
            self.gear = 1;
        }
        let Some(k) = clutch_of(self.gear) else {
            return;
        };
        let other = 1 - k;
        let mut pre = self.out.preselect;
        pre[k] = self.gear;
        // The idle shaft holds the next gear up, or reverse's neighbour, ready.
        pre[other] = match self.gear {
            REVERSE => 1,
            _ => self.preselect_next(i, frac),
        };
        self.out.preselect = pre;
        self.out.clutch[other] = ClutchCmd::Open;

        let engaged = i.engaged[k] == self.gear;
        let slip = i.engine_rpm - i.input_rpm[k];
        // Interlock: outside a shift, a clutch closes only once the other one has let
        // go (after R -> D, say), so the two gears never carry torque together.
        if i.normal_force_n[other] > self.cal.interlock_force_n {
            self.out.clutch[k] = ClutchCmd::Open;
            self.locked = false;
            return;
        }
        if !engaged {
            self.out.clutch[k] = ClutchCmd::Open;
            self.locked = false;
            return;
        }
        let guard = self.cal.stall_guard_rpm + (-self.rpm_rate).max(0.0) * self.cal.stall_release_s;
        if i.engine_rpm < guard && frac < 0.01 {
            // Rolling to a stop: open before the engine stalls.
            self.out.clutch[k] = ClutchCmd::Open;
            self.locked = false;
            return;
        }
        if self.locked {
            if i.engine_rpm < self.cal.stall_guard_rpm + 150.0 && self.gear == 1 && frac < 0.01 {
                self.locked = false;
            } else {
                self.out.clutch[k] = ClutchCmd::Force(self.cal.hold_force_n);
                self.plan_shift(now, i, frac);
                return;
            }
        }
        // Launch or creep: hold the engine at a target speed by slipping the clutch.
        let target_rpm =
            self.cal.launch_rpm.0 + frac * (self.cal.launch_rpm.1 - self.cal.launch_rpm.0);
        let torque = if frac < 0.01 {
            if i.brake_pct > 1.0 {
                0.0
            } else {
                self.cal.creep_torque_nm
            }
        } else {
            (i.engine_torque_nm + self.cal.slip_gain * (i.engine_rpm - target_rpm)).max(0.0)
        };
        if frac >= 0.01 && slip.abs() < self.cal.sync_slip_rpm && i.vehicle_kmh > 2.0 {
            self.locked = true;
            self.out.clutch[k] = ClutchCmd::Force(self.cal.hold_force_n);
        } else {
            self.out.clutch[k] = ClutchCmd::Force(self.force_for(torque));
        }
    }

    fn plan_shift(&mut self, now: Duration, i: &Inputs, frac: f64) {
        if !i.driver_ok {
            return;
        }
        let g = self.gear;
        let Some(to) = self.due(i, frac) else { return };
        let (Some(k), Some(kn)) = (clutch_of(g), clutch_of(to)) else {
            return;
        };
        if i.engaged[kn] != to {
            return; // wait for the synchroniser
        }
        if self.manual_target == Some(to) {
            self.manual_target = None;
        }
        let kind = if to > g {
            Kind::Up
        } else if i.throttle_pct > self.cal.power_downshift_throttle_pct {
            Kind::PowerDown
        } else {
            Kind::CoastDown
        };
        self.shift = Some(Shift {
            from: g,
            to,
            kind,
            phase: Phase::Fill,
            phase_start: now,
            off_force0: i.normal_force_n[k].max(self.force_for(i.engine_torque_nm.abs())),
            slip0: 0.0,
            te0: 0.0,
            braking: false,
            start: now,
            off_angle0: i.motor_angle_rad[k],
        });
    }

    /// The fill's on-coming command (position profile to the kiss point, see the
    /// calibration); true once the motor is at the kiss point.
    fn fill_on_coming(&mut self, s: &mut Shift, i: &Inputs, on: usize) -> bool {
        // A power-on downshift's on-coming clutch waits through the inertia phase
        // first: its fill ends just short of touching, so it drags on no second gear.
        let kiss = if s.kind == Kind::PowerDown {
            self.cal.kiss_angle_rad - 2.0 * self.cal.fill_kiss_tol_rad
        } else {
            self.cal.kiss_angle_rad
        };
        let age = i.motor_age[on].min(Duration::from_millis(20)).as_secs_f64();
        let angle_now = i.motor_angle_rad[on] + i.motor_speed_rad_s[on] * age;
        if angle_now >= kiss - self.cal.fill_brake_rad {
            s.braking = true;
        }
        // (The boost-and-brake profile overshoots by about one TCU cycle of travel;
        // the power-on downshift aims straight at its point and lets the position loop
        // slow the motor down: a few tens of ms more, no contact.)
        let aim = if s.braking || s.kind == Kind::PowerDown {
            kiss
        } else {
            kiss + self.cal.fill_boost_rad
        };
        self.out.clutch[on] = ClutchCmd::Position(aim);
        i.motor_angle_rad[on] >= kiss - self.cal.fill_kiss_tol_rad
    }

    /// Planned slip of a half cosine from `slip0` to zero over `total`, and the
    /// clutch torque [Nm] that changes the engine speed along it (positive: speeds the
    /// engine up when `slip0` < 0).
    fn slip_plan(&self, t: Duration, total: Duration, slip0: f64) -> (f64, f64) {
        let pi = std::f64::consts::PI;
        let r = rpm_to_torque_ramp(t, total);
        let slip_ref = slip0 * 0.5 * (1.0 + (pi * r).cos());
        let rate = if r < 1.0 {
            0.5 * pi * (pi * r).sin()
        } else {
            0.0
        };
        // d(slip_ref)/dt in rad/s^2 times the engine inertia; -slip0: the engine speed
        // rises when the slip goes from negative to zero.
        let torque = self.cal.engine_inertia * (-slip0 * pi / 30.0) * rate / total.as_secs_f64();
        (slip_ref, torque)
    }

    /// Downshifts (see the module docs): power-on with the inertia phase first, coast
    /// with the torque phase first.
    fn step_downshift(&mut self, now: Duration, i: &Inputs, mut s: Shift, off: usize, on: usize) {
        let t = now.saturating_sub(s.phase_start);
        let te = i.engine_torque_nm;
        let slip = i.engine_rpm - i.input_rpm[on];
        let power = s.kind == Kind::PowerDown;
        let total = self.cal.down_inertia_time;
        let mut next = None;
        match s.phase {
            Phase::Fill => {
                // Off-going: down to just above what it carries, so it can slip.
                let r = rpm_to_torque_ramp(t, self.cal.fill_time);
                let target = (self.force_for(te.abs()) * 1.1)
                    .max(self.cal.interlock_force_n * 2.0)
                    .min(s.off_force0);
                let off_cmd = s.off_force0 + (target - s.off_force0) * r * r;
                self.out.clutch[off] = ClutchCmd::Force(off_cmd);
                let at_kiss = self.fill_on_coming(&mut s, i, on);
                if (at_kiss && t >= self.cal.fill_time) || t >= self.cal.fill_timeout {
                    s.off_force0 = off_cmd;
                    s.slip0 = slip.min(0.0);
                    next = Some(if power { Phase::Inertia } else { Phase::Torque });
                }
            }
            Phase::Inertia if power => {
                // The off-going clutch slips and lets the engine run up along the plan;
                // the on-coming one waits just short of the kiss point (touching, it
                // would drag the engine up on a second gear).
                self.out.clutch[on] =
                    ClutchCmd::Position(self.cal.kiss_angle_rad - 2.0 * self.cal.fill_kiss_tol_rad);
                let (slip_ref, accel) = self.slip_plan(t, total, s.slip0);
                let t_off = te - accel + self.cal.slip_gain * (slip - slip_ref);
                let f = self.force_for(t_off.max(0.0));
                self.out.clutch[off] = ClutchCmd::Force(f);
                if slip > -self.cal.sync_slip_rpm || t >= total * 2 {
                    s.off_force0 = f;
                    next = Some(Phase::Torque);
                }
            }
            Phase::Torque => {
                let r = rpm_to_torque_ramp(t, self.cal.torque_time);
                // Power-on: the on-coming clutch takes the engine torque; coast: it takes
                // the drag torque (its slip is negative, it pulls the engine along).
                self.out.clutch[on] = ClutchCmd::Force(self.force_for(te.abs()) * r);
                self.out.clutch[off] = ClutchCmd::Force(s.off_force0 * (1.0 - r));
                // Over only once the off-going clutch has let go (its actuator lags its
                // ramp), so both never carry torque beyond this overlap.
                let released = i.normal_force_n[off] < self.cal.interlock_force_n;
                if t >= self.cal.torque_time && (released || t >= self.cal.torque_time * 2) {
                    s.slip0 = slip.min(0.0);
                    next = Some(if power { Phase::End } else { Phase::Inertia });
                }
            }
            Phase::Inertia => {
                // Coast: the on-coming clutch pulls the engine up to the lower gear's speed.
                self.out.clutch[off] = ClutchCmd::Open;
                let (slip_ref, accel) = self.slip_plan(t, total, s.slip0);
                let t_on = -te + accel + self.cal.slip_gain * (slip_ref - slip);
                self.out.clutch[on] = ClutchCmd::Force(self.force_for(t_on.max(0.0)));
                if slip > -self.cal.sync_slip_rpm || t >= total * 2 {
                    next = Some(Phase::End);
                }
            }
            Phase::End => {
                let carry = self.force_for(te.abs());
                if self.end_phase(t, &s, off, on, carry) {
                    return;
                }
            }
            Phase::Idle => {}
        }
        self.keep_shift(now, s, next);
    }

    /// The end phase, the same for every kind of shift: the off-going clutch open,
    /// the on-coming one clamped from what it `carry`s to its holding force. True
    /// once the shift is over (the new gear is in).
    fn end_phase(&mut self, t: Duration, s: &Shift, off: usize, on: usize, carry: f64) -> bool {
        self.out.clutch[off] = ClutchCmd::Open;
        let r = rpm_to_torque_ramp(t, self.cal.end_time);
        let f = carry + (self.cal.hold_force_n - carry) * r;
        self.out.clutch[on] = ClutchCmd::Force(f);
        if t >= self.cal.end_time {
            self.gear = s.to;
            self.locked = true;
            self.shift = None;
            return true;
        }
        false
    }

    /// Stores the shift, moved on to phase `next` at `now` if one is given.
    fn keep_shift(&mut self, now: Duration, mut s: Shift, next: Option<Phase>) {
        if let Some(p) = next {
            s.phase = p;
            s.phase_start = now;
        }
        self.shift = Some(s);
    }

    fn step_shift(&mut self, now: Duration, i: &Inputs, mut s: Shift) {
        let (Some(off), Some(on)) = (clutch_of(s.from), clutch_of(s.to)) else {
            self.shift = None;
            return;
        };
        if s.kind != Kind::Up {
            self.step_downshift(now, i, s, off, on);
            return;
        }
        let t = now.saturating_sub(s.phase_start);
        let carry = self.force_for(i.engine_torque_nm.max(0.0));
        let mut next = None;
        // Off-going release in position mode (see the calibration), over fill + torque.
        let release = {
            let r = rpm_to_torque_ramp(now.saturating_sub(s.start), self.cal.off_release_time);
            let kiss = self.cal.kiss_angle_rad - self.cal.off_release_undershoot_rad;
            ClutchCmd::Position(s.off_angle0.max(kiss) + (kiss - s.off_angle0.max(kiss)) * r)
        };
        let by_position = self.cal.off_release_by_position;
        match s.phase {
            Phase::Fill => {
                // Off-going clutch: down to just above what the engine needs, so it can
                // let go; ramped over the fill, since a step from the holding force
                // makes its position loop overshoot into the clearance (a torque hole).
                // The ramp is slow at first, where the diaphragm is soft and a newton
                // takes more motor travel, so the actuator can follow it.
                let r = rpm_to_torque_ramp(t, self.cal.fill_time);
                let target = (carry * 1.2).min(s.off_force0);
                let off_cmd = s.off_force0 + (target - s.off_force0) * r * r;
                self.out.clutch[off] = if by_position {
                    release
                } else {
                    ClutchCmd::Force(off_cmd)
                };
                let at_kiss = self.fill_on_coming(&mut s, i, on);
                if (at_kiss && t >= self.cal.fill_time) || t >= self.cal.fill_timeout {
                    // Ramp the off-going clutch out from where it is: if its actuator
                    // is still on the way down, a jump to the target would overshoot.
                    s.off_force0 = i.normal_force_n[off].clamp(target, off_cmd.max(target));
                    next = Some(Phase::Torque);
                }
            }
            Phase::Torque => {
                let r = rpm_to_torque_ramp(t, self.cal.torque_time);
                self.out.clutch[on] = ClutchCmd::Force(carry * r);
                self.out.clutch[off] = if by_position {
                    release
                } else {
                    ClutchCmd::Force(s.off_force0 * (1.0 - r))
                };
                if t >= self.cal.torque_time {
                    next = Some(Phase::Inertia);
                    s.slip0 = i.engine_rpm - i.input_rpm[on];
                    s.te0 = i.engine_torque_nm;
                }
            }
            Phase::Inertia => {
                self.out.clutch[off] = ClutchCmd::Open;
                let slip = i.engine_rpm - i.input_rpm[on];
                let r = rpm_to_torque_ramp(t, self.cal.inertia_time);
                // Planned slip: a half cosine from slip0 to zero, so the slip rate (and the
                // extra clutch torque that decelerates the engine) rises from zero and
                // falls back to zero at the synchronisation: no step in output torque
                // when the phase starts, and none when the clutch locks.
                let pi = std::f64::consts::PI;
                let slip_ref = s.slip0 * 0.5 * (1.0 + (pi * r).cos());
                // Torque to change the engine speed along the plan, plus feedback.
                let dw = s.slip0 * pi / 30.0;
                let rate = if r < 1.0 {
                    0.5 * pi * (pi * r).sin()
                } else {
                    0.0
                };
                let inertia_torque =
                    self.cal.engine_inertia * dw * rate / self.cal.inertia_time.as_secs_f64();
                if s.te0 > 0.0 && self.cal.upshift_torque_reduction > 0.0 {
                    let cut = self.cal.upshift_torque_reduction * inertia_torque.max(0.0);
                    self.out.torque_limit_nm = Some((s.te0 - cut).max(0.0));
                }
                let torque =
                    i.engine_torque_nm + inertia_torque + self.cal.slip_gain * (slip - slip_ref);
                self.out.clutch[on] = ClutchCmd::Force(self.force_for(torque.max(0.0)));
                if slip.abs() < self.cal.sync_slip_rpm || t >= self.cal.inertia_time * 2 {
                    next = Some(Phase::End);
                }
            }
            Phase::End => {
                if self.end_phase(t, &s, off, on, carry) {
                    return;
                }
            }
            Phase::Idle => {}
        }
        self.keep_shift(now, s, next);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rolling(selector: Selector, kmh: f64) -> Inputs {
        Inputs {
            selector,
            vehicle_kmh: kmh,
            engine_rpm: 2000.0,
            plant_ok: true,
            driver_ok: true,
            engaged: [3, 4],
            ..Inputs::default()
        }
    }

    #[test]
    fn reverse_is_refused_above_walking_speed_and_taken_below() {
        let mut s = Strategy::default();
        let out = s.step(Duration::ZERO, &rolling(Selector::R, 30.0));
        assert_eq!(out.clutch, [ClutchCmd::Open; 2]);
        assert_ne!(out.preselect[1], REVERSE);
        let out = s.step(Duration::from_millis(10), &rolling(Selector::R, 3.0));
        assert_eq!(out.preselect[1], REVERSE);
    }

    #[test]
    fn a_clutch_waits_until_the_other_has_let_go() {
        let mut s = Strategy::default();
        let mut i = rolling(Selector::D, 0.0);
        i.engaged = [1, 2];
        i.throttle_pct = 30.0;
        i.normal_force_n = [0.0, 400.0];
        let out = s.step(Duration::ZERO, &i);
        assert_eq!(out.clutch, [ClutchCmd::Open; 2]);
        i.normal_force_n = [0.0, 10.0];
        let out = s.step(Duration::from_millis(10), &i);
        assert!(
            matches!(out.clutch[0], ClutchCmd::Force(f) if f > 0.0),
            "{:?}",
            out.clutch
        );
    }
}
