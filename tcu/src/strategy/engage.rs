//! Engaging a forward gear while the car rolls, the one way every path takes: D or M
//! after N, R or P at speed, the plant back after a loss, a restart while rolling.
//!
//! The gear comes from the road speed and the pedal through the schedule, clamped so
//! that the engine ends up between its lowest pulling speed and the highest speed a
//! downshift may lead to (`engagement_gear`). Then, with the other clutch open:
//! - **Sync**: the synchroniser engages the gear on its shaft;
//! - **Fill**: the actuator travels to just short of the kiss point;
//! - **Slip**: the clutch brings the engine to the gear's speed along a half-cosine
//!   slip plan, from above (the driver revved the engine in N) or from below (idle);
//! - **Clamp**: synchronised, the force rises to the holding force over the end time,
//!   and the gear is in.
//!
//! From the slip on, the engine torque limit rises at a steady rate from what the
//! clutch carried, until it no longer limits: the drive comes back as a ramp, not a
//! step. While the clutch pulls the engine down, the limit is also no more than the
//! clutch can carry at its holding force less what the plan takes off the engine. D again while the clutch is still being let go (N for half a second) takes
//! that clutch over where it is.
use super::shift::KissApproach;
use super::slip_plan::{bounded_torque, ramp, SlipPlan};
use super::{clutch_of, ClutchCmd, Gear, Inputs, Phase, Strategy};
use std::time::Duration;

/// Where an engagement is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Stage {
    Sync,
    Fill(KissApproach),
    /// `sign`: +1 when the engine runs faster than the gear's shaft (the clutch slows it
    /// down), -1 when slower (the clutch pulls it up).
    Slip {
        since: Duration,
        plan: SlipPlan,
        sign: f64,
        /// The last torque command [Nm] and when it was given: it rises at a bounded
        /// rate.
        last: (f64, Duration),
    },
    /// Locked: the force rises from `force0` [N] to the holding force over the end
    /// time (a step would run the actuator at its current limit).
    Clamp {
        since: Duration,
        force0: f64,
    },
}

/// A rolling engagement in progress.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Engage {
    pub(crate) gear: Gear,
    pub(crate) stage: Stage,
}

/// The engine torque limit while the drive comes back: from what the clutch carried
/// when the engagement took it over, rising at the calibration's rate [Nm/s]; None
/// once it exceeds the engine's full load.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct TorqueRamp {
    pub(crate) since: Duration,
    pub(crate) from_nm: f64,
}

/// Clutches let go along a ramp when the driver selects N (or P, or a refused R)
/// while they carry torque: dumped at full load, the car would lurch (the torque
/// step) and the actuator would run at its current limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct NeutralRelease {
    /// When each clutch's release began, and how long its surplus and its torque
    /// take to go.
    pub(crate) since: [Duration; 2],
    pub(crate) surplus_time: [Duration; 2],
    pub(crate) release_time: [Duration; 2],
    /// Normal forces [N] when it began, and the gears the shafts held: a shaft keeps
    /// its gear until its clutch is open (a synchroniser does not let go under load).
    pub(crate) force0: [f64; 2],
    pub(crate) gear: [Gear; 2],
    /// The force that carries the engine torque when it began [N].
    pub(crate) carry0: [f64; 2],
    /// Which clutches are still being released.
    pub(crate) active: [bool; 2],
    /// The engine's drive torque when it began [Nm], 0 when it was braking.
    pub(crate) torque0: f64,
    /// The engine torque limit of the last step [Nm], and when it was set.
    pub(crate) cap_nm: f64,
    pub(crate) cap_at: Duration,
}

/// Below this pedal [%] a released clutch is taken to slip under an engine whose
/// torque is going: a lifted foot (the pedal reads in 0.1 % steps).
const FOOT_OFF_PCT: f64 = 5.0;

/// A slipping clutch let go with the foot off has its torque gone before this share of
/// the slip has closed (the rest in hand for the actuator's lag behind its ramp and for
/// the engine's own drag, which the time leaves out). At
/// half, with the force above the carrying force shed first (at the whole slipping
/// torque) and the shaft's rise left out, the plates still locked on 49 Nm after a
/// 1001 ms launch (30.4 m/s^3, `PROPTEST_RNG_SEED=16`); a faster ramp is a jerk of its
/// own: 36.1 m/s^3 at half the slip counted in full, 21.6 at three quarters, over the
/// grid of `p_with_the_foot_lifted_during_a_launch_lets_the_clutch_go_without_a_lock`.
const RELEASE_SLIP_SHARE: f64 = 0.75;

impl Strategy {
    /// Starts releasing the clutches that the last step had closed. A release in
    /// progress takes on a clutch that has closed since (R, then D while reverse's
    /// launch was under way and the forward creep still being let go: reverse's
    /// clutch was opened at once, 33 m/s^3).
    pub(super) fn start_release(&mut self, now: Duration, i: &Inputs) {
        let mut active = self.out.clutch.map(|c| c != ClutchCmd::Open);
        if active == [true, true] {
            // In the middle of a shift: the clutch that holds more is ramped, the other
            // opened at once, so the two never hold against each other for the whole
            // release (a tie-up).
            let f = i.normal_force_n;
            active = if f[0] >= f[1] {
                [true, false]
            } else {
                [false, true]
            };
        }
        // The torque falls from just above the force that carries the engine torque
        // (as an upshift's off-going clutch): a locked clutch's force above that
        // carries nothing more, and ramping through it would squeeze the whole torque
        // drop into the end.
        let carry = self.cal.force_for(i.engine_torque_nm.abs()) * self.cal.up_off_margin;
        let torque = i.engine_torque_nm.max(0.0);
        let mut r = self.release.unwrap_or(NeutralRelease {
            since: [now; 2],
            surplus_time: [Duration::ZERO; 2],
            release_time: [Duration::ZERO; 2],
            force0: i.normal_force_n,
            carry0: i.normal_force_n.map(|f| f.min(carry)),
            gear: self.out.preselect,
            active: [false; 2],
            torque0: torque,
            cap_nm: torque,
            cap_at: now,
        });
        for (k, closed) in active.into_iter().enumerate() {
            if closed && !r.active[k] {
                r.since[k] = now;
                r.force0[k] = i.normal_force_n[k];
                let slipping = i.engine_rpm - i.input_rpm[k] > 3.0 * self.cal.sync_slip_rpm;
                let foot_off_slip = slipping && i.throttle_pct < FOOT_OFF_PCT;
                r.carry0[k] = if foot_off_slip {
                    // The engine's torque is going: the slipping clutch's whole force is
                    // torque the car feels, none of it a surplus to shed first.
                    r.force0[k]
                } else if slipping {
                    // A clutch that slips under a driving engine starts under the engine
                    // torque instead, so the engine, its torque limit falling with the
                    // clutch's force, never slows into a lock halfway (reverse at 35
                    // km/h on full throttle, then D: the clutch locked as it was let go,
                    // 31 m/s^3).
                    let under = self.cal.force_for(i.engine_torque_nm.abs())
                        * self.cal.slipping_release_margin;
                    r.force0[k].min(under)
                } else {
                    r.force0[k].min(carry)
                };
                // Small torques go faster: a creeping clutch (15 Nm) let go over the
                // full second kept the next gear's clutch waiting (the interlock) for
                // 1.3 s after R -> D.
                let hold = self.cal.hold_force_n;
                let excess = ((r.force0[k] - r.carry0[k]) / (0.5 * hold)).clamp(0.0, 1.0);
                r.surplus_time[k] = self.cal.end_time.mul_f64(excess);
                let load = (r.carry0[k] / (hold * self.cal.full_release_share))
                    .clamp(self.cal.min_release_share, 1.0);
                r.release_time[k] = self.cal.neutral_release_time.mul_f64(load);
                if foot_off_slip {
                    // With the foot off the engine's torque goes, and the clutch's own
                    // pulls the engine down onto the shaft, which the same torque speeds
                    // up. Falling linearly over t from T, the clutch takes T t / (2 J)
                    // off the slip at the engine and a_in t / 2 at the shaft: together
                    // within RELEASE_SLIP_SHARE of it, or the plates lock on an engine
                    // still falling fast (P right after a full-throttle launch, 5500 rpm
                    // over 700 at the shaft: locked at 16 km/h on 80 Nm, 50 m/s^3).
                    let rad = super::slip_plan::RAD_S_PER_RPM;
                    let slip = (i.engine_rpm - i.input_rpm[k]) * rad;
                    let t = r.carry0[k] * self.cal.torque_per_newton;
                    let closing = t / self.cal.engine_inertia + self.input_rate[k].max(0.0) * rad;
                    if closing > 0.0 {
                        let most = 2.0 * RELEASE_SLIP_SHARE * slip / closing;
                        r.release_time[k] = r.release_time[k].min(Duration::from_secs_f64(most));
                    }
                }
                r.gear[k] = self.out.preselect[k];
                r.active[k] = true;
                r.torque0 = r.torque0.max(torque);
                r.cap_nm = r.cap_nm.max(torque);
            }
        }
        self.release = r.active.contains(&true).then_some(r);
    }

    /// The release's commands for the clutches the strategy has left open. A clutch is
    /// let go once its ramp is over and its force is down to a drag (the position loop
    /// lags its ramp): opened from more, it would drop its torque in one step.
    pub(super) fn step_release(&mut self, now: Duration, i: &Inputs) {
        let Some(mut r) = self.release else { return };
        if !i.plant_ok {
            // The safe state opens both clutches at once, release or not.
            self.release = None;
            return;
        }
        // First the locked clutch's surplus over the carrying force goes, over the end
        // time: no torque change, but a step would run the actuator at its limit and
        // make the plates slip (15 m/s^3 and 77 W measured). Then the torque, along a
        // force ramp, so it falls linearly (a ramp of the motor angle, as the upshift's
        // quick release uses, drops most of the force in its last quarter, where the
        // diaphragm is stiff: 66 m/s^3).
        let (since, surplus_time, release_time) = (r.since, r.surplus_time, r.release_time);
        let progress = |k: usize| {
            let t = now.saturating_sub(since[k]);
            let surplus = ramp(t, surplus_time[k]);
            let x = ramp(t.saturating_sub(surplus_time[k]), release_time[k]);
            (surplus, x)
        };
        // The engine torque follows the clutch released last.
        let x = (0..2)
            .filter(|&k| r.active[k])
            .map(|k| progress(k).1)
            .fold(1.0f64, f64::min);
        // The engine's torque follows the clutch's down: an engine left at full load
        // over a clutch let go flares up to its cut-off as the plates slip, and the
        // cut-off's torque drop jolts the car (13 m/s^3 measured at 40 km/h, full throttle).
        // And it falls to nothing as the engine nears its cut-off: locked in 1st at
        // full throttle (P at 45 km/h), the car drove the engine into its fuel cut
        // before the release was over, the clutch took the cut's drag torque, and the
        // hard over-rev guard opened it in one step (49 m/s^3).
        // The limit never falls faster than `release_torque_rate_nm_s`: N at 6500 rpm
        // would otherwise step it down at once.
        if r.torque0 > 0.0 {
            let (from, to) = self.cal.release_rev_limit_rpm;
            let rev = ((to - i.engine_rpm) / (to - from)).clamp(0.0, 1.0);
            let dt = now.saturating_sub(r.cap_at).as_secs_f64();
            let fall = self.cal.release_torque_rate_nm_s * dt;
            r.cap_nm = (r.torque0 * (1.0 - x).min(rev)).max(r.cap_nm - fall);
            r.cap_at = now;
            self.cap_torque(r.cap_nm);
        }
        for k in 0..2 {
            let (surplus, x) = progress(k);
            let carrying = x < 1.0 || i.normal_force_n[k] > self.cal.interlock_force_n;
            r.active[k] &= carrying && self.out.clutch[k] == ClutchCmd::Open;
            if r.active[k] {
                let f = if surplus < 1.0 {
                    r.force0[k] + (r.carry0[k] - r.force0[k]) * surplus
                } else {
                    r.carry0[k] * (1.0 - x)
                };
                self.out.clutch[k] = ClutchCmd::Force(f);
                self.out.preselect[k] = r.gear[k];
            }
        }
        self.release = r.active.contains(&true).then_some(r);
    }

    /// Engine speed [rpm] in forward gear `g` at the current output shaft speed.
    pub(super) fn rpm_at_output(&self, i: &Inputs, g: Gear) -> f64 {
        self.cal.engine_rpm_in(g, i.output_rpm)
    }

    /// Engine speed [rpm] in forward gear `g` at the vehicle's speed over ground: smooth
    /// where the shafts' speeds swing with the driveline's shuffle.
    pub(super) fn rpm_at_road_speed(&self, i: &Inputs, g: Gear) -> f64 {
        self.cal.engine_rpm_at_road_speed(i.vehicle_kmh, g)
    }

    /// Lowers this step's engine torque limit to `limit` [Nm] (the lowest request wins).
    pub(super) fn cap_torque(&mut self, limit: f64) {
        let l = self.out.torque_limit_nm.map_or(limit, |l| l.min(limit));
        self.out.torque_limit_nm = Some(l);
    }

    /// The forward gear to engage at this road speed and pedal: the schedule's (the
    /// lowest gear whose up line lies above the speed, so no upshift is due at once),
    /// then up while the engine would turn faster than a downshift may take it, and
    /// down while it would turn slower than the engine pulls (never into an over-rev).
    pub(super) fn engagement_gear(&self, i: &Inputs, frac: f64) -> Gear {
        let sch = &self.cal.schedule;
        let mut g: Gear = (1..6)
            .find(|&g| sch.up_at(g, frac).is_none_or(|up| i.vehicle_kmh <= up))
            .unwrap_or(6);
        let rpm = |g| self.rpm_at_output(i, g);
        while g < 6 && rpm(g) > self.cal.max_rpm_after_downshift {
            g += 1;
        }
        while g > 1
            && rpm(g) < self.cal.min_rpm_after_upshift
            && rpm(g - 1) <= self.cal.max_rpm_after_downshift
        {
            g -= 1;
        }
        g
    }

    /// The gears both shafts hold in N (and while reverse is refused): the engagement
    /// gear and the neighbour in band on the other shaft, so D finds its gear ready and
    /// no shaft is dragged to an over-speed (1st at 100 km/h would spin its shaft at
    /// 12,000 rpm). At a standstill: 1st and 2nd.
    pub(super) fn neutral_preselect(&self, i: &Inputs, frac: f64) -> [Gear; 2] {
        let g = self.engagement_gear(i, frac);
        let up_ok = g < 6 && self.rpm_at_output(i, g + 1) >= self.cal.min_rpm_after_upshift;
        let other = if g < 6 && (g == 1 || up_ok) {
            g + 1
        } else {
            g - 1
        };
        let mut pre = [0; 2];
        for gear in [g, other] {
            if let Some(k) = clutch_of(gear) {
                pre[k] = gear;
            }
        }
        pre
    }

    /// Starts the way into a forward gear from neutral or an open clutch: a rolling
    /// engagement when the chosen gear turns the engine at least at its lowest pulling
    /// speed, else the launch from 1st as from a standstill.
    pub(super) fn start_engagement(&mut self, i: &Inputs, frac: f64) {
        let g = self.engagement_gear(i, frac);
        self.shift = None;
        self.locked = false;
        let rolling = self.rpm_at_output(i, g) >= self.cal.min_rpm_after_upshift;
        self.gear = if rolling { g } else { 1 };
        self.torque_ramp = None;
        self.engage = rolling.then_some(Engage {
            gear: g,
            stage: Stage::Sync,
        });
    }

    /// One step of the engagement in progress: the clutch commands into `self.out`.
    pub(super) fn step_engage(&mut self, now: Duration, i: &Inputs, frac: f64, mut e: Engage) {
        if e.stage == Stage::Sync {
            // Until the gear is in its synchroniser, follow the road speed.
            e.gear = self.engagement_gear(i, frac);
            self.gear = e.gear;
        }
        let Some(k) = clutch_of(e.gear) else {
            self.engage = None;
            return;
        };
        let other = 1 - k;
        let mut pre = self.neutral_preselect(i, frac);
        pre[k] = e.gear;
        self.out.preselect = pre;
        self.out.clutch = [ClutchCmd::Open; 2];
        self.out.phase = Phase::Fill;
        if matches!(e.stage, Stage::Clamp { .. }) && self.stalling(i, frac) {
            // Braked towards a stop while the synchronised clutch clamps: opened before
            // the engine stalls, as when driving in the gear (`step_drive`). Braking at
            // 55 % at 8 km/h, the engagement locked 1st at 796 rpm and clamped on until
            // the hard guard opened it at 500 rpm, too late: the engine stalled (found
            // with the bus faults of `sim/tests/faults_paper.rs`). Only once synchronised:
            // while slipping the engine falls towards the shaft by design, and the
            // guard's look-ahead on that fall would open the clutch early.
            self.engage = None;
            self.locked = false;
            self.gear = e.gear;
            self.out.phase = Phase::Idle;
            return;
        }
        let free = i.normal_force_n[other] <= self.cal.interlock_force_n;
        let releasing = self.release.is_some_and(|r| r.active[k]);
        e.stage = match e.stage {
            Stage::Sync if i.engaged[k] == e.gear && releasing => {
                // D again while its clutch is still being let go: take it over from
                // where it is, no fill.
                self.take_over(now, i, k)
            }
            Stage::Sync if i.engaged[k] == e.gear && free => Stage::Fill(KissApproach::default()),
            Stage::Sync => Stage::Sync,
            Stage::Fill(mut a) => {
                // Aimed short of the kiss point, as a power-on downshift's: the fill
                // profile's boost overshoots into the plates, and with no other clutch
                // carrying the drive that bump is felt (18 m/s^3 measured).
                if a.step(true, i, k, &self.cal, &mut self.out) {
                    self.take_over(now, i, k)
                } else {
                    Stage::Fill(a)
                }
            }
            Stage::Slip {
                since,
                plan,
                sign,
                last,
            } => {
                self.out.phase = Phase::Inertia;
                let t = now.saturating_sub(since);
                let slip = i.engine_rpm - i.input_rpm[k];
                // Synchronised, or just past it (the input shaft shakes with the half
                // shafts: re-planning from a touch force dropped 33 Nm in one cycle
                // at 13 km/h, 32 m/s^3): clamp, and the gear is in.
                let past = slip * sign < 0.0 && slip.abs() < 3.0 * self.cal.sync_slip_rpm;
                if slip.abs() < self.cal.sync_slip_rpm || past {
                    self.locked = true;
                    Stage::Clamp {
                        since: now,
                        force0: i.normal_force_n[k],
                    }
                } else if slip * sign < 0.0 || t >= plan.total * self.cal.inertia_timeout_factor {
                    // Overtaken (the engine fell through the shaft's speed on its own)
                    // or late: plan again from here.
                    self.out.clutch[k] = ClutchCmd::Force(self.cal.touch_force_n);
                    self.slip_stage(
                        now,
                        slip,
                        self.cal.touch_force_n * self.cal.torque_per_newton,
                    )
                } else {
                    // The clutch torque that moves the engine along the plan: J
                    // dw/dt = Te - sign * Tc, plus feedback on the slip.
                    let (slip_ref, speed_up) = plan.at(t, self.cal.engine_inertia);
                    let feedback = self.cal.engage_slip_gain * (slip - slip_ref);
                    if sign > 0.0 {
                        // No more than the clutch carries at its holding force can pull
                        // the engine down: an engine driving harder than that, less what
                        // the plan takes off its speed, never meets the shaft (full
                        // throttle during a rolling engagement of 4th at 53 km/h: 2500
                        // rpm of slip at the clutch's 234 Nm for 3.5 s, 61 kW, until
                        // the late plan let go of it at once, 36.5 m/s^3). The car
                        // feels the slipping clutch's torque, not the engine's.
                        let most = self.cal.hold_force_n * self.cal.torque_per_newton;
                        self.cap_torque((most + speed_up - feedback).max(0.0));
                    }
                    let tc = sign * (i.engine_torque_nm - speed_up + feedback);
                    // Rising no faster than a launch's clutch torque, from what the
                    // clutch carries: the first command at 10 km/h with the engine at
                    // 5500 rpm took 39 Nm in one cycle through 1st (45 m/s^3).
                    // (From the last command, and no further than a launch's lead from
                    // what the clutch carries.)
                    let carried = i.normal_force_n[k] * self.cal.torque_per_newton;
                    let dt = now.saturating_sub(last.1).as_secs_f64();
                    // Both ways: taking over a slipping clutch still being let go (P at
                    // 14 km/h, then D) dropped 110 Nm in 0.12 s (47 m/s^3).
                    let rise = self.cal.revved_launch_rate_nm_s * dt;
                    let tc = bounded_torque(tc, last.0, rise, carried, self.cal.launch_max_lead_nm);
                    let f = self.cal.force_for(tc).max(self.cal.touch_force_n);
                    self.out.clutch[k] = ClutchCmd::Force(f);
                    Stage::Slip {
                        since,
                        plan,
                        sign,
                        last: (tc.max(0.0), now),
                    }
                }
            }
            Stage::Clamp { since, force0 } => {
                let x = ramp(now.saturating_sub(since), self.cal.end_time);
                let hold = self.cal.hold_force_n;
                self.out.clutch[k] = ClutchCmd::Force(force0 + (hold - force0) * x);
                self.out.phase = Phase::End;
                if x >= 1.0 {
                    self.out.phase = Phase::Idle;
                    self.engage = None;
                    return;
                }
                Stage::Clamp { since, force0 }
            }
        };
        if let Stage::Clamp { since, force0 } = e.stage {
            if since == now {
                // The clamp's first cycle holds the force the clutch has: left at the
                // stage's Open, the plates let go for a cycle at the sync (32 m/s^3).
                self.out.clutch[k] = ClutchCmd::Force(force0);
            }
        }
        self.engage = Some(e);
    }

    /// From a clutch at its kiss point, or one still being released: clamp it if it
    /// has not slipped, else slip the engine to its speed; either way the engine torque
    /// limit rises from what the clutch carries now, so the drive comes back as a ramp.
    fn take_over(&mut self, now: Duration, i: &Inputs, k: usize) -> Stage {
        // What the clutch passes on: its capacity while it slips, the engine's torque
        // (held down by the release) while it is locked.
        let capacity = i.normal_force_n[k] * self.cal.torque_per_newton;
        let carried = capacity.min(i.engine_torque_nm.max(0.0));
        self.torque_ramp = Some(TorqueRamp {
            since: now,
            from_nm: carried,
        });
        let slip = i.engine_rpm - i.input_rpm[k];
        if slip.abs() < self.cal.sync_slip_rpm {
            self.locked = true;
            Stage::Clamp {
                since: now,
                force0: i.normal_force_n[k],
            }
        } else {
            self.slip_stage(now, slip, capacity)
        }
    }

    /// The slip stage from `slip` [rpm] at `now`: a plan at the calibration's rate,
    /// the clutch carrying `from_nm`.
    fn slip_stage(&self, now: Duration, slip: f64, from_nm: f64) -> Stage {
        let rate = self.cal.engage_slip_rate_rpm_s;
        let total = Duration::from_secs_f64(slip.abs() / rate).max(self.cal.engage_min_time);
        Stage::Slip {
            since: now,
            plan: SlipPlan { slip0: slip, total },
            sign: if slip >= 0.0 { 1.0 } else { -1.0 },
            last: (from_nm, now),
        }
    }

    /// The engine torque limit of a drive coming back ([`TorqueRamp`]).
    pub(super) fn ramp_torque_limit(&mut self, now: Duration) {
        let Some(r) = self.torque_ramp else { return };
        let t = now.saturating_sub(r.since).as_secs_f64();
        let limit = r.from_nm + self.cal.engage_torque_rate_nm_s * t;
        if limit > self.cal.engine_full_load_nm {
            self.torque_ramp = None;
        } else {
            self.cap_torque(limit);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_util::{close, force, ms, rolling};
    use super::super::Selector;
    use super::*;

    /// In D at `kmh` with the output shaft at `output_rpm` and the pedal at `pct`.
    fn at(kmh: f64, output_rpm: f64, pct: f64) -> (Strategy, Inputs) {
        let mut i = rolling(Selector::D, kmh);
        i.output_rpm = output_rpm;
        i.throttle_pct = pct;
        (Strategy::default(), i)
    }

    #[test]
    fn the_engagement_gear_is_the_schedules_for_the_speed_and_the_pedal() {
        // 100 km/h is 850 rpm at the output (0.312 m tyres). At full throttle the
        // 3 -> 4 line is at 110 km/h: 3rd, 5311 rpm; foot off, every up line lies
        // below: 6th, 2321 rpm.
        let (s, i) = at(100.0, 850.0, 100.0);
        assert_eq!(s.engagement_gear(&i, 1.0), 3);
        assert!((s.rpm_at_output(&i, 3) - 850.0 * 6.247).abs() < 1.0);
        let (s, i) = at(100.0, 850.0, 0.0);
        assert_eq!(s.engagement_gear(&i, 0.0), 6);
        // 70 km/h at full throttle: 2nd (the 2 -> 3 line is at 75), 5622 rpm.
        let (s, i) = at(70.0, 595.0, 100.0);
        assert_eq!(s.engagement_gear(&i, 1.0), 2);
    }

    #[test]
    fn the_engagement_gear_is_clamped_to_the_engine_speed_band() {
        // The schedule's 1st would turn the engine at 7618 rpm, over the 6000 rpm a
        // downshift may reach: 2nd (4724 rpm).
        let (s, i) = at(40.0, 500.0, 100.0);
        assert_eq!(s.engagement_gear(&i, 1.0), 2);
        // Its 6th would turn it at 819 rpm, under the 1100 it pulls from: 5th gives
        // 1012, 4th 1332 rpm.
        let (s, i) = at(100.0, 300.0, 0.0);
        assert_eq!(s.engagement_gear(&i, 0.0), 4);
    }

    #[test]
    fn neutral_at_speed_preselects_the_gears_that_fit_it() {
        let (s, i) = at(100.0, 850.0, 0.0);
        assert_eq!(s.neutral_preselect(&i, 0.0), [5, 6]);
        let (s, i) = at(100.0, 850.0, 100.0);
        assert_eq!(s.neutral_preselect(&i, 1.0), [3, 4]);
        let (s, i) = at(0.0, 0.0, 0.0);
        assert_eq!(s.neutral_preselect(&i, 0.0), [1, 2]);
    }

    #[test]
    fn d_at_a_standstill_launches_in_first_and_at_speed_engages_rolling() {
        let (mut s, i) = at(0.0, 0.0, 0.0);
        s.start_engagement(&i, 0.0);
        assert_eq!((s.gear, s.engage), (1, None));
        let (mut s, i) = at(70.0, 595.0, 100.0);
        s.start_engagement(&i, 1.0);
        assert_eq!(s.gear, 2);
        assert_eq!(s.engage.map(|e| e.stage), Some(Stage::Sync));
    }

    #[test]
    fn a_slipping_clutch_let_go_with_the_foot_off_ramps_its_whole_torque_out_in_time() {
        // P right after a full-throttle launch: 5300 rpm over 900 at the shaft, 3000 N
        // on the slipping plates, the shaft rising 3000 rpm/s, the foot just lifted.
        let (mut s, mut i) = at(8.0, 300.0, 0.0);
        i.engaged = [1, 2];
        i.engine_rpm = 5300.0;
        i.input_rpm = [900.0, 560.0];
        i.normal_force_n = [3000.0, 0.0];
        i.engine_torque_nm = 150.0;
        s.out.clutch = [ClutchCmd::Force(3000.0), ClutchCmd::Open];
        s.input_rate = [3000.0, 1860.0];
        s.start_release(ms(0), &i);
        let r = s.release.expect("a release");
        // No surplus to shed first: the ramp starts from the whole force.
        assert_eq!((r.surplus_time[0], r.carry0[0]), (Duration::ZERO, 3000.0));
        // Over before three quarters of the slip have closed: the clutch's torque
        // pulls the engine down (T / J) and speeds the shaft up (a_in), each falling
        // with the ramp.
        // 4400 rpm is 460.8 rad/s; 234 Nm on 0.2 kg m^2 is 1170 rad/s^2 at the engine,
        // 3000 rpm/s is 314.2 rad/s^2 at the shaft: 1.5 * 460.8 / 1484.2 = 0.466 s.
        assert!((s.cal.torque_per_newton * 3000.0 - 234.0).abs() < 1e-9);
        let got = r.release_time[0].as_secs_f64();
        assert!((got - 0.4657).abs() < 0.0005, "{got} s");
        // Linear in force from the start: half of it at half the time.
        s.out.clutch = [ClutchCmd::Open; 2];
        s.step_release(r.release_time[0] / 2, &i);
        assert!(close(force(s.out.clutch[0]), 1500.0), "{:?}", s.out.clutch);
    }

    #[test]
    fn a_rolling_engagement_slipping_at_full_load_cuts_the_engine_so_the_clutch_can_pull_it_down() {
        // 4th engaging at 53 km/h, the pedal floored meanwhile: the engine at 4500 rpm
        // and 244 Nm over a shaft at 2000, the clutch at its 3000 N (234 Nm). The plan
        // (2500 rpm at 2000 rpm/s: 1.25 s) is 0.1 s old.
        let (mut s, mut i) = at(53.0, 450.0, 100.0);
        i.engine_rpm = 4500.0;
        i.input_rpm = [2800.0, 2000.0];
        i.normal_force_n = [0.0, 3000.0];
        i.engine_torque_nm = 244.0;
        let e = Engage {
            gear: 4,
            stage: s.slip_stage(ms(0), 2500.0, 234.0),
        };
        s.step_engage(ms(100), &i, 1.0, e);
        assert!(matches!(
            s.engage.map(|e| e.stage),
            Some(Stage::Slip { .. })
        ));
        assert!(close(force(s.out.clutch[1]), 3000.0), "{:?}", s.out.clutch);
        // At 0.1 s the plan is at 2460.7 rpm and takes 16.4 Nm off the engine (0.2 kg
        // m^2); 0.1 Nm/rpm on the 39.3 rpm behind it is 3.9 Nm more: the engine may
        // drive with 234 - 16.4 - 3.9 = 213.7 Nm, so the clutch's 234 Nm pulls it down
        // along the plan. Without the cap the engine's 244 Nm held it at 4500 rpm.
        let limit = s.out.torque_limit_nm.expect("a torque limit");
        assert!((limit - 213.7).abs() < 0.05, "{limit} Nm");
    }

    #[test]
    fn the_rolling_engagement_waits_for_the_synchroniser_then_fills() {
        let (mut s, mut i) = at(70.0, 595.0, 100.0);
        i.engaged = [1, 0];
        let out = s.step(Duration::ZERO, &i);
        // Neutral shown until the gear is in; 2nd on the even shaft, 1st left alone.
        assert_eq!((out.gear_actual, out.gear_target), (0, 2));
        assert_eq!(out.preselect[1], 2);
        assert_eq!(out.clutch, [ClutchCmd::Open; 2]);
        i.engaged = [1, 2];
        s.step(Duration::from_millis(10), &i);
        let out = s.step(Duration::from_millis(20), &i);
        assert!(matches!(out.clutch[1], ClutchCmd::Position(_)), "{out:?}");
        assert_eq!(out.clutch[0], ClutchCmd::Open);
    }
}
