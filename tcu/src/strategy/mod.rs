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

mod calibration;
mod drive;
mod gear_choice;
mod io;
mod manual;
mod selector;
mod shift;
mod slip_plan;
mod status;

pub use calibration::{Calibration, FORCE_AIDED_KISS_RAD};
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
