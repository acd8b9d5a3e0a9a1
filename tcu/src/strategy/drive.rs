//! Driving in a gear without a shift: launch, creep, hold, stall guard and interlock.
use super::{clutch_of, ClutchCmd, Inputs, Strategy, REVERSE};
use std::time::Duration;

impl Strategy {
    /// No shift in progress: launch, creep, hold, and decide on the next shift.
    pub(super) fn step_drive(&mut self, now: Duration, i: &Inputs, frac: f64) {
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
        if i.engine_rpm < guard && frac < self.cal.pedal_off_frac {
            // Rolling to a stop: open before the engine stalls.
            self.out.clutch[k] = ClutchCmd::Open;
            self.locked = false;
            return;
        }
        if self.locked {
            if i.engine_rpm < self.cal.stall_guard_rpm + self.cal.unlock_margin_rpm
                && self.gear == 1
                && frac < self.cal.pedal_off_frac
            {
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
        let torque = if frac < self.cal.pedal_off_frac {
            if i.brake_pct > self.cal.creep_brake_pct {
                0.0
            } else {
                self.cal.creep_torque_nm
            }
        } else {
            (i.engine_torque_nm + self.cal.slip_gain * (i.engine_rpm - target_rpm)).max(0.0)
        };
        if frac >= self.cal.pedal_off_frac
            && slip.abs() < self.cal.sync_slip_rpm
            && i.vehicle_kmh > self.cal.lock_min_kmh
        {
            self.locked = true;
            self.out.clutch[k] = ClutchCmd::Force(self.cal.hold_force_n);
        } else {
            self.out.clutch[k] = ClutchCmd::Force(self.cal.force_for(torque));
        }
    }
}
