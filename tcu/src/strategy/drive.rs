//! Driving in a gear without a shift: launch, creep, hold, stall guard and interlock.
use super::slip_plan::{bounded_torque, RAD_S_PER_RPM};
use super::{clutch_of, ClutchCmd, Inputs, Strategy, NEUTRAL, REVERSE};
use std::time::Duration;

/// A launching clutch keeps no more torque than can fall to its locked value within
/// this share of the slip left (the rest in hand for the status's lag and the
/// dual-mass flywheel's swing). At 0.5 the plates still locked with 40 Nm on them when
/// the engine, revved in N and falling 8000 rpm/s with the foot off, met the shaft (31.2
/// m/s^3; 52.7 revved in P, then D and M), `PROPTEST_RNG_SEED=23` and `25` with 1024
/// timelines; at 0.35 they measure 11.4 and 14.3.
const LAUNCH_SLIP_SHARE: f64 = 0.35;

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
        if self.gear == REVERSE || self.gear == 6 {
            // No upshift to take the engine off its cut-off (see the calibration).
            let (from, to) = self.cal.no_upshift_rev_limit_rpm;
            // Linear: a smooth step (zero slope at both ends) measured more jerk, 15.1
            // against 13.0 m/s^3, its steeper middle swinging the half shafts harder.
            let share = (to - i.engine_rpm) / (to - from);
            if share < 1.0 {
                self.cap_torque(self.cal.engine_full_load_nm * share.max(0.0));
            }
        }
        let other = 1 - k;
        let mut pre = self.out.preselect;
        pre[k] = self.gear;
        // Reverse goes in only once no forward clutch is being let go and the car is
        // down to walking speed: the release after R drives the car on for a second
        // (reverse was engaged at 7.5 km/h).
        let forward_releasing = self.release.is_some_and(|r| r.active[other]);
        let too_fast = i.vehicle_kmh > self.cal.reverse_max_kmh && !self.rolling_back;
        if self.gear == REVERSE && (forward_releasing || too_fast) {
            pre[k] = NEUTRAL;
        }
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
        if self.stalling(i, frac) {
            // Rolling to a stop: open before the engine stalls. Braking counts as
            // the foot off: a touch of throttle with the brake down (5 % and 50 %
            // measured) otherwise dragged the engine into a stall as the car stopped.
            self.out.clutch[k] = ClutchCmd::Open;
            self.locked = false;
            return;
        }
        if self.locked {
            // Pedal or not: a touch of throttle does not hold a braked car, and locked
            // in 1st the brakes would drag the engine into a stall (299 rpm measured
            // at 1.5 % throttle and 32 % brake); slipping, the launch control holds it.
            if self.lugging_in_first(i) {
                self.locked = false;
            } else {
                self.out.clutch[k] = ClutchCmd::Force(self.cal.hold_force_n);
                self.plan_shift(now, i, frac);
                return;
            }
        }
        // Launch or creep: hold the engine at a target speed by slipping the clutch.
        // It starts from an open clutch (last cycle's command).
        let starts = matches!(self.out.clutch[k], ClutchCmd::Open);
        let target_rpm =
            self.cal.launch_rpm.0 + frac * (self.cal.launch_rpm.1 - self.cal.launch_rpm.0);
        let torque = if frac < self.cal.pedal_off_frac {
            if self.braking(i) {
                0.0
            } else {
                self.cal.creep_torque_nm
            }
        } else {
            (i.engine_torque_nm + self.cal.slip_gain * (i.engine_rpm - target_rpm)).max(0.0)
        };
        let torque = self.launch_from_revved(now, i, k, target_rpm, torque, starts);
        // Never locked where it would unlock at once, judged from the road speed too:
        // a launch from an engine still winding down shook the driveline (the input
        // and output shafts' speeds swung through the engine's), a momentary sync at
        // 2.2 km/h clamped 1st, whose road speed turns the engine at 285 rpm, and it
        // stalled.
        if frac >= self.cal.pedal_off_frac
            && slip.abs() < self.cal.sync_slip_rpm
            && i.vehicle_kmh > self.cal.lock_min_kmh
            && !self.lugging_in_first(i)
            && !(self.gear == 1 && self.rpm_at_road_speed(i, 1) < self.unlock_rpm())
        {
            self.locked = true;
            self.revved_launch = false;
            self.limited_launch = false;
            self.launch_cmd = None;
            self.out.clutch[k] = ClutchCmd::Force(self.cal.hold_force_n);
        } else {
            self.out.clutch[k] = ClutchCmd::Force(self.cal.force_for(torque));
        }
    }
}

impl Strategy {
    /// The brake is down: more than the creep's threshold, so the driver wants no
    /// drive (creep stops, a downshift counts as coasting, the stall guard acts).
    pub(super) fn braking(&self, i: &Inputs) -> bool {
        i.brake_pct > self.cal.creep_brake_pct
    }

    /// In 1st under the stall guard plus the unlock margin: too slow to stay locked.
    fn lugging_in_first(&self, i: &Inputs) -> bool {
        self.gear == 1 && i.engine_rpm < self.unlock_rpm()
    }

    /// The engine speed [rpm] under which 1st does not stay locked.
    fn unlock_rpm(&self) -> f64 {
        self.cal.stall_guard_rpm + self.cal.unlock_margin_rpm
    }

    /// The stall guard: the engine under 700 rpm, or under more when its speed is
    /// falling (it opens that much earlier), with the foot off or the brake down.
    pub(super) fn stalling(&self, i: &Inputs, frac: f64) -> bool {
        let braking = self.braking(i);
        let release_s = if braking {
            self.cal.stall_release_braking_s
        } else {
            self.cal.stall_release_s
        };
        let guard = self.cal.stall_guard_rpm + (-self.rpm_rate).max(0.0) * release_s;
        i.engine_rpm < guard && (frac < self.cal.pedal_off_frac || braking)
    }

    /// A launch with the engine far above its target (the driver floored it in P or
    /// N, then selected D), or against the car's motion: the clutch torque rises at a steady rate from what the
    /// clutch carries now, and the engine torque limit ramps up from zero, instead of
    /// the full clamp at once (130 m/s^3 of jerk measured). Any other launch is left
    /// alone. (Limited against the carried torque, not the last command: the command
    /// would run on while the plates are still closing the clearance.)
    fn launch_from_revved(
        &mut self,
        now: Duration,
        i: &Inputs,
        k: usize,
        target_rpm: f64,
        torque: f64,
        starts: bool,
    ) -> f64 {
        // Or against the car's motion (R while it still rolls forwards, D while it
        // still rolls back, both allowed under walking speed): the clutch has to turn
        // the car round (142 m/s^3 of jerk measured at full throttle).
        let moving = i.vehicle_kmh > self.cal.stopped_kmh;
        let against = moving && (self.gear == REVERSE) != self.rolling_back;
        // Revved when the launch begins (the clutch still open): a full-throttle
        // launch flares past the margin once under way, and is left alone. It stays
        // revved until the engine is near its target: handing over to the launch's
        // own slip gain at the margin commanded its full torque at once (111 m/s^3
        // measured at 30 % throttle).
        let above = i.engine_rpm > target_rpm + self.cal.revved_margin_rpm;
        let near = i.engine_rpm < target_rpm + self.cal.revved_near_rpm;
        let open = i.normal_force_n[k] < self.cal.interlock_force_n;
        let was_revved = self.revved_launch;
        self.revved_launch = (above && open) || (was_revved && !near);
        let carried = i.normal_force_n[k] * self.cal.torque_per_newton;
        let step = self.cal.revved_launch_rate_nm_s * self.cal.revved_launch_lead.as_secs_f64();
        // A launch whose first command is more than the rate allows (the pedal was
        // down before D: N at 30 % for 0.6 s, the engine at 1863 rpm and rising, took
        // 110 Nm at once, 111 m/s^3) stays rate-limited until the clutch locks.
        // So does one that begins with the engine rising through its target (N at
        // 20 % for 0.6 s: 1448 rpm and rising 1700 rpm/s against a 1580 rpm target;
        // the launch's gain grabbed as it flared past, 37.8 m/s^3).
        // A creep (the foot off) is never limited.
        let pedal = i.throttle_pct / 100.0 >= self.cal.pedal_off_frac;
        let ahead = self.rpm_rate.max(0.0) * self.cal.launch_look_ahead.as_secs_f64();
        let flaring = pedal && (torque > carried + step || i.engine_rpm + ahead > target_rpm);
        self.limited_launch = flaring || (self.limited_launch && !starts);
        if !self.revved_launch && !against && !self.limited_launch {
            self.launch_cmd = None;
            return torque;
        }
        // The engine torque limit ramps up from zero once, as a revved launch begins:
        // the ramp is dropped when it reaches full load, and must not start again (the
        // engine torque fell from 244 to 2 Nm mid-launch, 105 m/s^3).
        let entering = self.revved_launch && !was_revved;
        if self.torque_ramp.is_none() && (entering || against) {
            self.torque_ramp = Some(super::engage::TorqueRamp {
                since: now,
                from_nm: 0.0,
            });
        }
        let torque = if self.revved_launch {
            // Bring the engine down to its target along an exponential of time
            // constant `revved_approach`: the clutch takes the engine's torque plus
            // J * (w - w_target) / tau, which falls to nothing as it arrives (the
            // launch's own gain undershot the target and opened the clutch: 148 m/s^3).
            let gain = self.cal.engine_inertia / self.cal.revved_approach.as_secs_f64();
            (i.engine_torque_nm + gain * (i.engine_rpm - target_rpm) * RAD_S_PER_RPM).max(0.0)
        } else {
            torque
        };
        // As the slip closes, the clutch torque comes to what it carries once locked,
        // T_e - J * a_in, and the slip to zero along an exponential of time constant
        // `sync_approach`: locking with the engine still falling at the full clamp
        // (234 Nm carried, 176 Nm from the engine) shook the half shafts, 41 m/s^3.
        let slip = i.engine_rpm - i.input_rpm[k];
        let torque = if slip > 0.0 {
            let j = self.cal.engine_inertia;
            // With the foot off, the locked value is taken from the engine's torque to
            // come, its drag (under nothing), not the torque it still reports: that lags
            // the pedal, and a command held up by it fell too late, at the actuator's
            // pace (the revved launch, foot lifted in M: the plates held 430 N as the
            // engine met the shaft, the clutch torque from +60 to -24 Nm in 0.12 s, 31.2
            // m/s^3, `PROPTEST_RNG_SEED=30`).
            let engine_nm = if pedal {
                i.engine_torque_nm
            } else {
                i.engine_torque_nm.min(0.0)
            };
            let locked = engine_nm - j * self.input_rate[k] * RAD_S_PER_RPM;
            let sync = locked
                + j * (slip / self.cal.sync_approach.as_secs_f64() + self.cal.sync_min_rate_rpm_s)
                    * RAD_S_PER_RPM;
            // And no more than can fall to that locked value, at the rate the
            // command may fall, before the slip is gone: falling at rate r from T
            // above it, the clutch takes (T - T_lock)^2 / (2 J r) more off the slip.
            // The engine revved in P, M with the foot off: the revved launch held 114
            // Nm as the input shaft, rising with the car, met the engine still falling
            // 6500 rpm/s (75 m/s^3).
            let r = self.cal.revved_launch_rate_nm_s;
            let fall = (2.0 * j * r * LAUNCH_SLIP_SHARE * slip * RAD_S_PER_RPM).sqrt();
            torque.min(sync.max(0.0)).min((locked + fall).max(0.0))
        } else {
            torque
        };
        // Both ways at a bounded rate from the last command, and never more than
        // `launch_max_lead_nm` from what the clutch carries: the jerk through the
        // driveline follows the clutch torque's rate. (Against the carried torque
        // alone, the command waited on the plates' clearance: 117 Nm/s, and the
        // engine flared to its cut-off at 80 %.)
        // A command older than the lead is another launch's: D again while P or N
        // was letting the clutch go (at 47 Nm) took the command of the launch before P,
        // half a second old, and stepped to 87 Nm in one cycle (32.9 m/s^3).
        let (last, at) = match self.launch_cmd {
            Some(c) if !starts && now.saturating_sub(c.1) <= self.cal.revved_launch_lead => c,
            // (The first limited cycle may rise as far as the rate allows over the
            // lead.)
            _ => (carried, now.saturating_sub(self.cal.revved_launch_lead)),
        };
        let rise = self.cal.revved_launch_rate_nm_s * now.saturating_sub(at).as_secs_f64();
        // A revved launch holds its engine down with the torque limit, and its
        // command stays closer (the rate times `revved_launch_lead`).
        let lead = if self.revved_launch {
            step
        } else {
            self.cal.launch_max_lead_nm
        };
        let cmd = bounded_torque(torque, last, rise, carried, lead);
        self.launch_cmd = Some((cmd, now));
        cmd
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_util::{force, road_kmh, rolling};
    use super::super::Selector;
    use super::*;

    #[test]
    fn without_an_upshift_left_the_engine_torque_falls_to_nothing_at_6900_rpm() {
        let mut s = Strategy::default();
        let mut i = rolling(Selector::R, 50.0);
        i.engaged = [1, REVERSE];
        i.throttle_pct = 100.0;
        s.gear = REVERSE;
        s.locked = true;
        let limit = |s: &mut Strategy, i: &Inputs, rpm: f64, t: u64| {
            let i = Inputs {
                engine_rpm: rpm,
                input_rpm: [rpm, rpm],
                ..*i
            };
            s.step(Duration::from_millis(t), &i).torque_limit_nm
        };
        let full = s.cal.engine_full_load_nm;
        assert_eq!(limit(&mut s, &i, 6400.0, 0), None);
        assert_eq!(limit(&mut s, &i, 6650.0, 10), Some(0.5 * full));
        assert_eq!(limit(&mut s, &i, 6950.0, 20), Some(0.0));
        // 6th too (a fresh strategy: this one takes the car to roll backwards); 5th
        // upshifts instead.
        let mut s = Strategy {
            locked: true,
            ..Strategy::default()
        };
        i.selector = Selector::D;
        i.engaged = [5, 6];
        i.vehicle_kmh = road_kmh(&s.cal, 6650.0, 6);
        s.gear = 6;
        assert_eq!(limit(&mut s, &i, 6650.0, 30), Some(0.5 * full));
        s.gear = 5;
        assert_ne!(limit(&mut s, &i, 6650.0, 40), Some(0.5 * full));
    }

    #[test]
    fn with_the_foot_off_a_revved_launch_sheds_its_torque_whatever_the_engine_still_reports() {
        // A revved launch in 1st, the foot just lifted: the engine at 2500 rpm over the
        // shaft's 1500, 1700 N (132.6 Nm) on the plates. The engine's torque lags the
        // pedal: it may still report 85 Nm, or already its drag, -16 Nm.
        let command = |engine_nm: f64| {
            let mut s = Strategy {
                gear: 1,
                revved_launch: true,
                ..Strategy::default()
            };
            let mut i = rolling(Selector::D, road_kmh(&s.cal, 1500.0, 1));
            i.engaged = [1, 2];
            i.engine_rpm = 2500.0;
            i.input_rpm = [1500.0, 0.0];
            i.normal_force_n = [1700.0, 0.0];
            i.engine_torque_nm = engine_nm;
            force(s.step(Duration::from_secs(3), &i).clutch[0])
        };
        // Either way the command falls as fast as it may, 12 Nm (600 Nm/s for 20 ms)
        // under what the plates carry: 120.6 Nm. (Taken from the 85 Nm, the torque
        // once locked would be 85 Nm and the command would rise to 144.6.)
        let floor = (1700.0 * 0.078 - 12.0) / 0.078;
        assert!((command(85.0) - floor).abs() < 1e-6, "{}", command(85.0));
        assert!((command(-16.0) - floor).abs() < 1e-6, "{}", command(-16.0));
    }

    /// Standing in D with 1st and 2nd engaged, engine at 1000 rpm.
    fn standing() -> Inputs {
        let mut i = rolling(Selector::D, 0.0);
        i.engaged = [1, 2];
        i.engine_rpm = 1000.0;
        i
    }

    #[test]
    fn a_clutch_waits_until_the_other_has_let_go() {
        let mut s = Strategy::default();
        let mut i = standing();
        i.throttle_pct = 30.0;
        i.normal_force_n = [0.0, 400.0];
        let out = s.step(Duration::ZERO, &i);
        assert_eq!(out.clutch, [ClutchCmd::Open; 2]);
        i.normal_force_n = [0.0, 10.0];
        let out = s.step(Duration::from_millis(10), &i);
        // Launch: engine torque 0 plus 0.3 Nm/rpm below the 1820 rpm target: none.
        assert_eq!(out.clutch[0], ClutchCmd::Force(0.0));
        i.engine_rpm = 2320.0;
        let out = s.step(Duration::from_millis(20), &i);
        // 500 rpm above the target, the launch's gain asks 150 Nm; a launch that
        // flares past its target rises from what the clutch carries (nothing) at 600
        // Nm/s, 20 ms ahead: 12 Nm, over 0.078 Nm/N.
        assert!((force(out.clutch[0]) - 12.0 / 0.078).abs() < 1e-6);
    }

    #[test]
    fn the_car_creeps_until_the_brake_is_pressed() {
        let mut s = Strategy::default();
        let mut i = standing();
        let out = s.step(Duration::ZERO, &i);
        assert!((force(out.clutch[0]) - 15.0 / 0.078).abs() < 1e-9);
        assert_eq!(out.preselect, [1, 2]);
        i.brake_pct = 1.5;
        let out = s.step(Duration::from_millis(10), &i);
        assert_eq!(out.clutch[0], ClutchCmd::Force(0.0));
    }

    #[test]
    fn the_stall_guard_opens_early_when_the_engine_speed_falls() {
        let at = |rpm: f64| {
            let mut i = standing();
            i.engine_rpm = rpm;
            Strategy::default().step(Duration::ZERO, &i).clutch[0]
        };
        // Steady: the guard is at 700 rpm.
        assert_eq!(at(699.0), ClutchCmd::Open);
        assert!(force(at(701.0)) > 0.0);
        assert!(force(at(840.0)) > 0.0);
        // Falling at 1000 rpm/s, it rises by 0.15 s of that, to 850 rpm (braking: by
        // 0.3 s, to 1000 rpm).
        let falling_to = |rpm: f64, brake: f64| {
            let mut s = Strategy::default();
            let mut i = standing();
            i.brake_pct = brake;
            i.engine_rpm = rpm + 100.0;
            s.step(Duration::ZERO, &i);
            i.engine_rpm = rpm;
            let out = s.step(Duration::from_millis(100), &i);
            assert!((s.rpm_rate + 1000.0).abs() < 1e-9, "{}", s.rpm_rate);
            out.clutch[0]
        };
        assert_eq!(falling_to(840.0, 0.0), ClutchCmd::Open);
        assert!(force(falling_to(860.0, 0.0)) > 0.0);
        assert_eq!(falling_to(990.0, 20.0), ClutchCmd::Open);
    }

    #[test]
    fn the_launch_clutch_locks_once_synchronised_and_rolling() {
        let mut s = Strategy::default();
        let mut i = standing();
        i.throttle_pct = 30.0;
        i.input_rpm = [1000.0 - 39.0, 0.0];
        i.vehicle_kmh = 2.0;
        let out = s.step(Duration::ZERO, &i);
        assert_ne!(out.clutch[0], ClutchCmd::Force(3000.0), "not above 2 km/h");
        // Synchronised shafts at 2.1 km/h are a driveline swing: 1st at that road
        // speed turns the engine at 272 rpm, under the 850 rpm it would unlock at.
        i.vehicle_kmh = 2.1;
        let out = s.step(Duration::from_millis(10), &i);
        assert_ne!(
            out.clutch[0],
            ClutchCmd::Force(3000.0),
            "not at 272 rpm by the road"
        );
        assert!(!s.locked);
        i.vehicle_kmh = 7.9; // 1026 rpm by the road
        let out = s.step(Duration::from_millis(20), &i);
        assert_eq!(out.clutch[0], ClutchCmd::Force(3000.0));
        assert!(s.locked);
        // In 1st with the pedal released, it slips again below 700 + 150 rpm (slowly
        // enough that the stall guard stays near 700 rpm).
        i.throttle_pct = 0.0;
        i.engine_rpm = 851.0;
        s.step(Duration::from_secs(1), &i);
        assert!(s.locked);
        i.engine_rpm = 849.0;
        s.step(Duration::from_secs(2), &i);
        assert!(!s.locked);
    }
}
