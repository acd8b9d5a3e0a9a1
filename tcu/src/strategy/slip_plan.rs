//! Time profiles of the shift phases: the linear ramp and the half-cosine slip plan.
use std::time::Duration;

/// Share of `total` that `t` has covered, 0..=1 (1 at once when `total` is zero, so a
/// phase of zero length is a step).
pub(crate) fn ramp(t: Duration, total: Duration) -> f64 {
    if total.is_zero() {
        1.0
    } else {
        (t.as_secs_f64() / total.as_secs_f64()).clamp(0.0, 1.0)
    }
}

/// A clutch torque command [Nm] moved towards `demand` from the `last` one by at most
/// `rise` either way, and kept within `lead` of what the clutch `carried`: the jerk
/// through the driveline follows the clutch torque's rate, and a command that ran on
/// while the plates closed their clearance would land on them in one step. Used by the
/// limited launches and the rolling engagement's slip stage.
pub(crate) fn bounded_torque(demand: f64, last: f64, rise: f64, carried: f64, lead: f64) -> f64 {
    let hi = (last + rise).min(carried + lead);
    let lo = (last - rise).max(carried - lead).max(0.0).min(hi);
    demand.clamp(lo, hi)
}

/// Engine and shaft speeds are in rpm, the inertia torques in rad/s^2.
pub(crate) const RAD_S_PER_RPM: f64 = std::f64::consts::PI / 30.0;

/// Planned slip of an inertia phase: a half cosine from `slip0` [rpm] to zero over
/// `total`, so the slip rate (and the extra clutch torque that changes the engine
/// speed) rises from zero and falls back to zero at the synchronisation: no step in
/// output torque when the phase starts, and none when the clutch locks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SlipPlan {
    /// Slip at the start of the phase [rpm].
    pub(crate) slip0: f64,
    pub(crate) total: Duration,
}

impl SlipPlan {
    /// The planned slip [rpm] at `t` into the phase, and the clutch torque [Nm] that
    /// changes the speed of an engine of `engine_inertia` [kg m^2] along it (positive:
    /// speeds the engine up, as when `slip0` < 0).
    pub(crate) fn at(&self, t: Duration, engine_inertia: f64) -> (f64, f64) {
        let pi = std::f64::consts::PI;
        let r = ramp(t, self.total);
        let slip_ref = self.slip0 * 0.5 * (1.0 + (pi * r).cos());
        let rate = if r < 1.0 {
            0.5 * pi * (pi * r).sin()
        } else {
            0.0
        };
        // d(slip_ref)/dt in rad/s^2 times the engine inertia; -slip0: the engine speed
        // rises when the slip goes from negative to zero.
        let torque = engine_inertia * (-self.slip0 * pi / 30.0) * rate / self.total.as_secs_f64();
        (slip_ref, torque)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::strategy::test_util::ms;

    #[test]
    fn the_ramp_runs_from_0_to_1_and_a_zero_length_is_a_step() {
        assert_eq!(ramp(ms(50), ms(100)), 0.5);
        assert_eq!(ramp(ms(150), ms(100)), 1.0);
        assert_eq!(ramp(ms(0), ms(0)), 1.0);
    }

    #[test]
    fn the_slip_follows_a_half_cosine_to_zero() {
        let p = SlipPlan {
            slip0: -400.0,
            total: ms(400),
        };
        let (s0, t0) = p.at(ms(0), 0.2);
        assert_eq!((s0, t0), (-400.0, 0.0));
        let (s1, t1) = p.at(ms(200), 0.2);
        assert!((s1 + 200.0).abs() < 1e-9, "{s1}");
        // Peak rate at half-time: 0.2 kg m^2 * (400 rpm * pi / 30) * pi / 2 / 0.4 s.
        let pi = std::f64::consts::PI;
        assert!((t1 - 0.2 * (400.0 * pi / 30.0) * 0.5 * pi / 0.4).abs() < 1e-9);
        assert!((t1 - 32.899).abs() < 1e-3, "{t1}");
        let (s2, t2) = p.at(ms(400), 0.2);
        assert_eq!((s2, t2), (0.0, 0.0));
        assert_eq!(p.at(ms(800), 0.2), (0.0, 0.0));
    }

    #[test]
    fn a_positive_slip_plans_a_torque_that_slows_the_engine_down() {
        let p = SlipPlan {
            slip0: 600.0,
            total: ms(600),
        };
        let (s, t) = p.at(ms(150), 0.2);
        assert!(
            (s - 600.0 * 0.5 * (1.0 + 0.5f64.sqrt())).abs() < 1e-9,
            "{s}"
        );
        assert!(t < 0.0, "{t}");
    }
}
