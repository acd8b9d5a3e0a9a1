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
//! In a coast upshift (the engine dragging) the torque phase has no torque to hand over:
//! the on-coming clutch, slipping behind the engine, cannot carry the drag, so the drag
//! fades on the off-going clutch alone and the on-coming one waits touching.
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
//!
//! The modules, one per concern:
//! - `calibration`: every tuning value, its unit and its reason;
//! - `io`: the inputs the strategy reads and the outputs it commands;
//! - `status`: the phase and refusal values, coded by the DBC's value tables;
//! - `selector`: P, R, N, D, M and the safe state when the plant is lost;
//! - `drive`: launch, creep, hold, stall guard and interlock outside a shift;
//! - `engage`: the gear to engage while rolling, and the engagement itself;
//! - `gear_choice`: the schedule, the lug guard, the preselection, the shift start;
//! - `manual`: Up/Down requests in M and their refusals;
//! - `slip_plan`: the ramps and the half-cosine slip plan of the inertia phases;
//! - `shift`: the shift itself, one typed state per phase.

mod calibration;
mod drive;
mod engage;
mod gear_choice;
mod io;
mod manual;
mod selector;
mod shift;
mod slip_plan;
mod status;

pub use calibration::Calibration;
pub use io::{
    clutch_of, ClutchCmd, Gear, Inputs, Outputs, Selector, ShiftRequest, NEUTRAL, REVERSE,
};
pub use status::{Phase, Refusal};

use shift::Shift;
use std::time::Duration;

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
    /// The input shafts' speeds at the last step [rpm], and their filtered rates
    /// [rpm/s] (the same filter as the engine's).
    last_input_rpm: [f64; 2],
    input_rate: [f64; 2],
    /// A rolling engagement in progress, and the torque limit of the drive coming back.
    engage: Option<engage::Engage>,
    torque_ramp: Option<engage::TorqueRamp>,
    release: Option<engage::NeutralRelease>,
    /// The launch began with the engine revved (see `drive::launch_from_revved`).
    revved_launch: bool,
    /// The launch's clutch torque is rate-limited both ways until it locks (see
    /// `drive::launch_from_revved`).
    limited_launch: bool,
    /// The last command of a limited launch [Nm], and when it was given.
    launch_cmd: Option<(f64, Duration)>,
    /// The car rolls backwards (reverse moved it and it has not stopped since).
    rolling_back: bool,
    /// The plant was lost: the gear is engaged afresh once it is back.
    plant_lost: bool,
    /// The hard guard opened a clutch the strategy had closed: the gear is chosen
    /// afresh. And how often that happened.
    guard_tripped: bool,
    guard_trips: u64,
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

    /// A kiss point [rad] written by a tester (UDS 0x2E, standing in P or N) or read
    /// back from the non-volatile memory: the fills aim at it from now on.
    pub fn set_kiss_angle(&mut self, rad: f64) {
        self.cal.kiss_angle_rad = rad;
    }

    /// The upshifts' torque and inertia phase times written by a tester (UDS 0x2E,
    /// standing in P or N) or read back from the non-volatile memory; `None` keeps
    /// the calibration's.
    pub fn set_phase_times(&mut self, torque: Option<Duration>, inertia: Option<Duration>) {
        if let Some(t) = torque {
            self.cal.torque_time = t;
        }
        if let Some(t) = inertia {
            self.cal.inertia_time = t;
        }
    }

    /// Each clutch's kiss point [rad] as learned (UDS 0x31 LearnKissPoints) or
    /// read back from the non-volatile memory; `None` aims at `kiss_angle_rad`.
    pub fn set_learned_kiss(&mut self, learned: [Option<f64>; 2]) {
        self.cal.learned_kiss_rad = learned;
    }

    pub fn outputs(&self) -> &Outputs {
        &self.out
    }

    /// How many times the hard over/under-rev guard has opened a clutch.
    pub fn guard_trips(&self) -> u64 {
        self.guard_trips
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
                // First-order filter (see the calibration): ENG_Speed is fine-grained, but one cycle's
                // difference jumps when a clutch grabs.
                let a = (dt / self.cal.rpm_rate_filter_s).min(1.0);
                self.rpm_rate += a * ((i.engine_rpm - r0) / dt - self.rpm_rate);
                for k in 0..2 {
                    let raw = (i.input_rpm[k] - self.last_input_rpm[k]) / dt;
                    self.input_rate[k] += a * (raw - self.input_rate[k]);
                }
            }
        }
        self.last_rpm = Some((now, i.engine_rpm));
        self.last_input_rpm = i.input_rpm;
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
        self.step_release(now, i);
        self.ramp_torque_limit(now);
        self.guard(i);
        self.out
    }

    /// The last line under the strategy: a clutch is never closed on a shaft that
    /// would drive the engine past its cut-off, nor while the engine is stalling.
    fn guard(&mut self, i: &Inputs) {
        for k in 0..2 {
            let closing = match self.out.clutch[k] {
                ClutchCmd::Open => false,
                ClutchCmd::Force(f) => f > 0.0,
                ClutchCmd::Position(a) => a > self.cal.kiss(k),
            };
            let over = i.input_rpm[k] > self.cal.over_rev_guard_rpm;
            let under = i.engine_rpm < self.cal.under_rev_guard_rpm;
            if closing && (over || under) {
                self.out.clutch[k] = ClutchCmd::Open;
                self.guard_tripped = true;
                self.guard_trips += 1;
            }
        }
    }
}

#[cfg(test)]
mod test_util;

#[cfg(test)]
mod tests {
    use super::test_util::rolling;
    use super::*;

    #[test]
    fn the_engine_speed_rate_is_filtered_over_50_ms() {
        let mut s = Strategy::default();
        let mut i = rolling(Selector::D, 30.0);
        s.step(Duration::ZERO, &i);
        assert_eq!(s.rpm_rate, 0.0);
        // -100 rpm in 10 ms is -10000 rpm/s; the filter takes 10/50 of the step.
        i.engine_rpm = 1900.0;
        s.step(Duration::from_millis(10), &i);
        assert!((s.rpm_rate + 2000.0).abs() < 1e-6, "{}", s.rpm_rate);
        // A gap longer than the time constant takes the raw rate at once.
        i.engine_rpm = 1800.0;
        s.step(Duration::from_millis(110), &i);
        assert!((s.rpm_rate + 1000.0).abs() < 1e-6, "{}", s.rpm_rate);
    }

    #[test]
    fn the_hard_guard_opens_a_clutch_whose_shaft_would_over_rev_the_engine() {
        let mut s = Strategy::default();
        // Locked in 1st, below the 1 -> 2 line (15 km/h at 0 %).
        let mut i = rolling(Selector::D, 10.0);
        i.engaged = [1, 2];
        i.engine_rpm = 2000.0;
        i.input_rpm = [2000.0, 1300.0];
        s.gear = 1;
        s.locked = true;
        assert_eq!(
            s.step(Duration::ZERO, &i).clutch[0],
            ClutchCmd::Force(3000.0)
        );
        // The wheels turn the 1st gear's shaft at 7051 rpm: open, whatever the strategy.
        i.input_rpm[0] = 7051.0;
        let out = s.step(Duration::from_millis(10), &i);
        assert_eq!(out.clutch[0], ClutchCmd::Open);
        assert_eq!(s.guard_trips(), 1);
        // And under 500 rpm of engine speed every closed clutch opens.
        let mut s = Strategy::default();
        i.input_rpm[0] = 2000.0;
        s.gear = 1;
        s.locked = true;
        i.engine_rpm = 499.0;
        assert_eq!(s.step(Duration::ZERO, &i).clutch[0], ClutchCmd::Open);
    }

    #[test]
    fn a_request_outside_m_is_refused_once_at_its_rising_edge() {
        let mut s = Strategy::default();
        let mut i = rolling(Selector::D, 30.0);
        i.shift_request = ShiftRequest::Up;
        let out = s.step(Duration::ZERO, &i);
        assert_eq!(out.refused, Refusal::NotInManual);
        // The refusal is held while the paddle stays pulled, and after.
        let out = s.step(Duration::from_millis(10), &i);
        assert_eq!(out.refused, Refusal::NotInManual);
        i.shift_request = ShiftRequest::None;
        let out = s.step(Duration::from_millis(20), &i);
        assert_eq!(out.refused, Refusal::NotInManual);
        assert_eq!(s.last_request, ShiftRequest::None);
    }
}
