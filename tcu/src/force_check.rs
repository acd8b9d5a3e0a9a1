//! Plausibility of the clamp force the actuators report (`ACT1_Status`, `ACT2_Status`)
//! against their motor angle, for the frames E2E profile 1 lets through by chance. The
//! plates carry no force before they touch: the diaphragm presses them only once the
//! piston has closed the clearance, which no clutch the TCU can be calibrated for does
//! short of [`LOWEST_KISS_RAD`]. One forged `ACT1_Status` saying the open clutch 1 clamps
//! 8000 N at its stop in steady 2nd tripped the interlock (a clutch closes only once the
//! other has let go), and the TCU opened the clutch holding 2nd for a cycle: 2801 N where
//! it held 3000 N (`sim/tests/forged_status.rs`).
//!
//! The bound is not the kiss point in use: after a clutch change that may be the worn
//! one's (12 rad, say) where the new clutch presses from 8.3 rad, and its frames must
//! still be taken, to drive and to learn the new kiss point. Lining wear only moves the
//! contact to a larger angle. A force reported past the bound is not judged: any force up
//! to the diaphragm's may be genuine there.
use crate::kiss_learn::LOWEST_KISS_RAD;

/// A clamp force above this [N] needs the plates touching: four times the interlock's
/// 50 N, which a released clutch at its kiss point stays far below.
pub const FORCE_MIN_N: f64 = 200.0;

/// Why a clamp force cannot be the clutch's at that motor angle, or `None` when it can.
pub fn inconsistency(force_n: f64, motor_angle_rad: f64) -> Option<String> {
    (force_n > FORCE_MIN_N && motor_angle_rad < LOWEST_KISS_RAD).then(|| {
        format!(
            "{force_n:.0} N of clamp force at motor angle {motor_angle_rad:.2} rad, short of \
             {LOWEST_KISS_RAD} rad, where no clutch's plates touch yet"
        )
    })
}

/// How long a clutch must have been commanded open before a clamp on it waits for the
/// next frame [s]: a fill the TCU aborts goes on pressing for a few milliseconds (the
/// motor turns at up to 400 rad/s), and the forged frames this stops come in a steady gear.
pub const OPEN_SETTLED: std::time::Duration = std::time::Duration::from_millis(50);

/// Whether a frame's clamp force on a clutch the TCU holds open waits for the next frame
/// to repeat it: the clutch was released (at most `interlock_n` in the last frame acted
/// on, with its frames arriving: `link_ok`) and this frame says it clamps. Such a clamp
/// trips the interlock, which opens the other clutch; one forged `ACT1_Status` with the
/// open clutch 1 at 12 rad and 3000 N (past [`LOWEST_KISS_RAD`], so plausible by itself)
/// in steady 2nd made the TCU open the clutch holding 2nd for a cycle. A real clamp on an
/// open clutch (a runaway actuator) repeats in every frame and trips it 10 ms later. The
/// frames after start or a loss are taken as they are until the link is back (three
/// valid frames): there is nothing recent to compare them with.
pub fn clamp_unconfirmed(
    commanded_open: bool,
    link_ok: bool,
    last_acted_n: f64,
    force_n: f64,
    interlock_n: f64,
) -> bool {
    commanded_open && link_ok && last_acted_n <= interlock_n && force_n > interlock_n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_clamp_force_needs_the_plates_touching() {
        // Open at the stop, or touching: anything the actuator can be.
        assert_eq!(inconsistency(0.0, 0.0), None);
        assert_eq!(inconsistency(3000.0, 9.5), None);
        // A new clutch pressing from 8.3 rad, whatever kiss point is in use.
        assert_eq!(inconsistency(250.0, 8.3), None);
        // Up to 200 N at any angle (a sensor's offset, a plate dragging).
        assert_eq!(inconsistency(200.0, 0.0), None);
        let forged = inconsistency(8000.0, 0.0);
        assert!(forged.is_some_and(|w| w.contains("8000 N")));
        // The edge: 6 rad.
        assert!(inconsistency(500.0, 5.99).is_some());
        assert_eq!(inconsistency(500.0, 6.0), None);
    }

    #[test]
    fn a_clamp_appearing_on_an_open_clutch_waits_for_the_next_frame() {
        // Released, then clamping: wait.
        assert!(clamp_unconfirmed(true, true, 0.0, 3000.0, 50.0));
        assert!(clamp_unconfirmed(true, true, 50.0, 50.1, 50.0));
        // Commanded closed (a fill, a clamp): a rising force is what was asked for.
        assert!(!clamp_unconfirmed(false, true, 0.0, 3000.0, 50.0));
        // Still releasing (falling), or no clamp: nothing to wait for.
        assert!(!clamp_unconfirmed(true, true, 2000.0, 1500.0, 50.0));
        assert!(!clamp_unconfirmed(true, true, 0.0, 50.0, 50.0));
        // The frames after start or a loss, until the link is back: taken as they are.
        assert!(!clamp_unconfirmed(true, false, 0.0, 3000.0, 50.0));
    }

    #[test]
    fn the_dbc_states_the_interlock_force_the_tcu_confirms_against() {
        let dbc = include_str!("../../dbc/dct.dbc");
        let cal = crate::strategy::Calibration::default();
        for k in 1..=2 {
            let said = format!(
                "ACT{k}_NormalForce above the interlock's {} N",
                cal.interlock_force_n
            );
            assert!(
                dbc.contains(&said),
                "the DBC's ACT{k}_Status comment: {said}"
            );
        }
    }

    #[test]
    fn the_bound_is_the_lowest_kiss_point_a_tester_may_write() {
        let d = dct_uds::Description::tcu();
        let range = d
            .did_named("KissPointAngle")
            .and_then(|did| did.write_range)
            .expect("KissPointAngle is written within a range");
        assert_eq!(range[0], LOWEST_KISS_RAD);
    }
}
