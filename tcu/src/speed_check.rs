//! Plausibility of what the plant reports in `DCT_Status` and `ENG_Status` (speeds, and
//! the engine's torque), for the frames E2E profile 1 lets through by chance: about one
//! random frame in 1920 on an ID passes its 8-bit CRC and counter window. One such frame
//! in the middle of an upshift, with the plant's own gears but other shaft speeds (or an
//! engine speed of 200 rpm), made the TCU end the shift wrongly: 0.3 s later the on-coming
//! clutch was open where it held 2227 N, and the engine 1822 rpm off
//! (`sim/tests/forged_status.rs`).
//!
//! Two checks, from physics that no genuine frame breaks:
//! - within one `DCT_Status`: a shaft with a gear engaged turns at the final drive's
//!   output speed times that gear's overall ratio, and the vehicle at the output's speed
//!   over the tyre (the half shafts' twist apart);
//! - between `ENG_Status` frames: the crank cannot change speed faster than
//!   [`ENGINE_RATE_RPM_PER_S`], nor (in the models) the torque by more than
//!   [`ENGINE_TORQUE_REACH_NM`]; a frame that jumps further is acted on only when the next
//!   frame confirms it. One `ENG_Status` with the engine's speed but 400 Nm (or -300 Nm)
//!   in the torque phase of the 2 -> 3 upshift changed the off-going clutch's release: it
//!   held 269 N where it held 242, or was open where it held 662 N.
use dct_core::Timestamp;
use std::time::Duration;

/// How far an engaged shaft's reported speed may be from the output's times the
/// gear's overall ratio [rpm], plus [`SHAFT_TOL_SHARE`] of the latter: the signals'
/// resolution is 2 rpm (shaft) and 0.5 rpm (output, times an overall ratio of up to
/// 15.3 in 1st and reverse); the paper and simple plants differ by 4.8 rpm at most
/// over the scenario files and launches at 10..100 % pedal (measured from `dct-sim`
/// logs). A gear mesh is rigid: more is not that gear.
pub const SHAFT_TOL_RPM: f64 = 25.0;
pub const SHAFT_TOL_SHARE: f64 = 0.02;
/// How far the vehicle speed may be from the output's over the tyre [km/h]: the half
/// shafts' shuffle gives 4.0 km/h at most in the same runs.
pub const VEHICLE_TOL_KMH: f64 = 10.0;
/// Fastest change of engine speed [rpm/s]. The paper engine's crank and DMF primary
/// (0.13 kg m^2) take 250 Nm of full load or up to about 500 Nm from a clamping clutch:
/// 3800 rad/s^2, 37 000 rpm/s. The fastest in the paper plant's runs above is 9900
/// rpm/s (99 rpm between frames). The simple plant's engine starts at idle in one step
/// (0 to 795 rpm between its first two frames): that speed is acted on one frame later,
/// when the next frame confirms it. A frame's change is compared with this over the
/// time since the frame it is compared with, at least one `ENG_Status` cycle.
pub const ENGINE_RATE_RPM_PER_S: f64 = 50_000.0;
/// Largest change of engine torque between two frames the check lets through without
/// confirmation [Nm]: 60 % of the engine's 250 Nm full load. The models change it by 117 Nm
/// at most between frames (the simple plant's, when the TCU's torque limit cuts in; the
/// paper plant's 107) over the scenario files and launches at 10..100 % pedal
/// (`tests/test_speed_check_margins.py`). Unlike a speed, a torque is no integral: after a
/// gap it may be anywhere in its range, so the reach does not grow with the time between
/// the frames. A frame beyond it (a real engine's fuel cut, or the first frame after a gap
/// in which the torque moved further) is acted on one frame later, when the next frame
/// confirms it.
pub const ENGINE_TORQUE_REACH_NM: f64 = 150.0;

/// What a `DCT_Status` frame says, as the checks need it.
#[derive(Debug, Clone, Copy)]
pub struct StatusSpeeds {
    /// The gears it reports engaged (odd, even shaft; 0 none).
    pub engaged: [u8; 2],
    pub input_rpm: [f64; 2],
    pub output_rpm: f64,
    pub vehicle_kmh: f64,
    /// Input 1, input 2, output, vehicle at the end of their signal's range: a check
    /// that needs one of them is left out.
    pub saturated: [bool; 4],
}

/// Why a `DCT_Status` frame's speeds cannot be the gearbox's, or `None` when they can.
/// `overall_ratio[g - 1]` is gear g's (1..6, 7 reverse).
pub fn inconsistency(
    s: &StatusSpeeds,
    overall_ratio: &[f64; 7],
    tyre_radius_m: f64,
) -> Option<String> {
    for (k, shaft) in ["odd", "even"].iter().enumerate() {
        let g = s.engaged[k];
        let Some(r) = usize::from(g)
            .checked_sub(1)
            .and_then(|i| overall_ratio.get(i))
        else {
            continue; // no gear: the shaft turns freely
        };
        if s.saturated[k] || s.saturated[2] {
            continue;
        }
        let want = r * s.output_rpm;
        if (s.input_rpm[k] - want).abs() > SHAFT_TOL_RPM + SHAFT_TOL_SHARE * want {
            return Some(format!(
                "{shaft} shaft at {:.0} rpm in gear {g}, where the output's {:.1} rpm gives {want:.0}",
                s.input_rpm[k], s.output_rpm
            ));
        }
    }
    let kmh = s.output_rpm * std::f64::consts::TAU / 60.0 * tyre_radius_m * 3.6;
    if !s.saturated[2] && !s.saturated[3] && (s.vehicle_kmh - kmh).abs() > VEHICLE_TOL_KMH {
        return Some(format!(
            "vehicle at {:.1} km/h, where the output's {:.1} rpm gives {kmh:.1}",
            s.vehicle_kmh, s.output_rpm
        ));
    }
    None
}

/// What an `ENG_Status` frame says, as the check needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EngineReading {
    pub rpm: f64,
    pub torque_nm: f64,
}

/// Which of an `ENG_Status` frame's values is beyond the engine's reach.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Beyond {
    Speed,
    Torque,
}

/// The engine check: a frame is acted on when its speed and torque are within reach of
/// the frame acted on last, or of the frame before it (two frames in a row agree).
#[derive(Debug, Clone, Default)]
pub struct EngineStatus {
    acted: Option<(Timestamp, EngineReading)>,
    seen: Option<(Timestamp, EngineReading)>,
}

/// What [`EngineStatus::admit`] decided.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Admitted {
    /// The frame is acted on.
    pub act: bool,
    /// A frame held before that this one did not confirm (a forged or corrupted frame,
    /// never acted on), and which of its values was beyond reach.
    pub unconfirmed: Option<(EngineReading, Beyond)>,
}

impl EngineStatus {
    /// One `ENG_Status` frame that E2E let through, at `now`.
    pub fn admit(&mut self, now: Timestamp, r: EngineReading, cycle: Duration) -> Admitted {
        // Which value of `r` is beyond reach of the frame `(t, v)`, if any.
        let beyond = |(t, v): (Timestamp, EngineReading)| {
            let dt = now.saturating_sub(t).max(cycle).as_secs_f64();
            if (r.rpm - v.rpm).abs() > ENGINE_RATE_RPM_PER_S * dt {
                Some(Beyond::Speed)
            } else if (r.torque_nm - v.torque_nm).abs() > ENGINE_TORQUE_REACH_NM {
                Some(Beyond::Torque)
            } else {
                None
            }
        };
        let seen = self.seen.replace((now, r));
        let act = self.acted.is_none_or(|a| beyond(a).is_none())
            || seen.is_some_and(|s| beyond(s).is_none());
        let unconfirmed = seen
            .filter(|s| Some(*s) != self.acted)
            .and_then(|s| beyond(s).map(|b| (s.1, b)));
        if act {
            self.acted = Some((now, r));
        }
        Admitted { act, unconfirmed }
    }

    /// Forgets both (the engine's status was lost: a restarted plant's engine may be at
    /// any speed).
    pub fn forget(&mut self) {
        *self = EngineStatus::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);
    const CYCLE: Duration = Duration::from_millis(10);
    /// The built-in vehicle's overall ratios (vehicle/dct250.toml): 3rd 6.247, 4th 4.441.
    fn ratios() -> [f64; 7] {
        crate::strategy::Calibration::default().overall_ratio
    }

    fn status(engaged: [u8; 2], input_rpm: [f64; 2], output_rpm: f64) -> StatusSpeeds {
        let kmh = output_rpm * std::f64::consts::TAU / 60.0 * 0.312 * 3.6;
        StatusSpeeds {
            engaged,
            input_rpm,
            output_rpm,
            vehicle_kmh: kmh,
            saturated: [false; 4],
        }
    }

    #[test]
    fn engaged_shafts_turn_with_the_output() {
        // 3rd engaged at 400 rpm at the output: 2499 rpm; 4th preselected: 1776.
        let ok = status([3, 4], [2499.0, 1776.0], 400.0);
        assert_eq!(inconsistency(&ok, &ratios(), 0.312), None);
        // A free shaft may turn at any speed.
        let free = status([3, 0], [2499.0, 7000.0], 400.0);
        assert_eq!(inconsistency(&free, &ratios(), 0.312), None);
        // The tolerance: 25 rpm and 2 % of 2499 rpm.
        let edge = status([3, 4], [2499.0 + 74.0, 1776.0], 400.0);
        assert_eq!(inconsistency(&edge, &ratios(), 0.312), None);
        let off = status([3, 4], [2499.0 + 76.0, 1776.0], 400.0);
        assert!(inconsistency(&off, &ratios(), 0.312).is_some_and(|w| w.contains("odd shaft")));
        let forged = status([3, 4], [8000.0, 8000.0], 400.0);
        assert!(inconsistency(&forged, &ratios(), 0.312).is_some());
        let mut fast = ok;
        fast.vehicle_kmh += 10.5;
        assert!(inconsistency(&fast, &ratios(), 0.312).is_some_and(|w| w.contains("vehicle")));
    }

    #[test]
    fn a_signal_at_its_range_end_is_left_out() {
        // 6th at the output signal's end (2047.5 rpm, 240.7 km/h on this tyre; downhill
        // the car can be faster): the vehicle's 255 km/h no longer fits the output's.
        let mut top = status([0, 6], [0.0, 5590.0], 2047.5);
        top.vehicle_kmh = 255.0;
        assert!(inconsistency(&top, &ratios(), 0.312).is_some());
        top.saturated[2] = true;
        assert_eq!(inconsistency(&top, &ratios(), 0.312), None);
    }

    fn at(rpm: f64, torque_nm: f64) -> EngineReading {
        EngineReading { rpm, torque_nm }
    }

    #[test]
    fn an_engine_speed_jump_needs_the_next_frame() {
        let mut e = EngineStatus::default();
        let act = |a: Admitted| a.act;
        assert!(
            act(e.admit(Duration::ZERO, at(3000.0, 100.0), CYCLE)),
            "the first frame"
        );
        assert!(
            act(e.admit(10 * MS, at(3400.0, 100.0), CYCLE)),
            "400 rpm in 10 ms: in reach"
        );
        // 200 rpm in one frame: held; the next, back at 3400, is acted on and reports it.
        assert!(!act(e.admit(20 * MS, at(200.0, 100.0), CYCLE)));
        assert_eq!(
            e.admit(30 * MS, at(3420.0, 100.0), CYCLE),
            Admitted {
                act: true,
                unconfirmed: Some((at(200.0, 100.0), Beyond::Speed))
            }
        );
        // A jump the next frame confirms: acted on at that frame, nothing reported.
        assert!(!act(e.admit(40 * MS, at(1000.0, 100.0), CYCLE)));
        assert_eq!(
            e.admit(50 * MS, at(1010.0, 100.0), CYCLE),
            Admitted {
                act: true,
                unconfirmed: None
            }
        );
        // The reach grows with the time since: 1500 rpm after 40 ms without a frame.
        assert!(act(e.admit(90 * MS, at(2510.0, 100.0), CYCLE)));
        // After a loss anything goes.
        e.forget();
        assert!(act(e.admit(500 * MS, at(800.0, 100.0), CYCLE)));
    }

    #[test]
    fn an_engine_torque_jump_needs_the_next_frame() {
        let mut e = EngineStatus::default();
        let act = |a: Admitted| a.act;
        assert!(act(e.admit(Duration::ZERO, at(2000.0, 150.0), CYCLE)));
        // 149 Nm in one cycle: in reach (the models' largest is 117).
        assert!(act(e.admit(10 * MS, at(2000.0, 1.0), CYCLE)));
        assert!(act(e.admit(20 * MS, at(2000.0, 150.0), CYCLE)));
        // 400 Nm at the engine's speed: held, and reported when the next frame is back.
        assert!(!act(e.admit(30 * MS, at(2000.0, 400.0), CYCLE)));
        assert_eq!(
            e.admit(40 * MS, at(2005.0, 148.0), CYCLE),
            Admitted {
                act: true,
                unconfirmed: Some((at(2000.0, 400.0), Beyond::Torque))
            }
        );
        // A fuel cut, 150 to -20 Nm, confirmed by the next frame: acted on one cycle late.
        assert!(!act(e.admit(50 * MS, at(2000.0, -20.0), CYCLE)));
        assert_eq!(
            e.admit(60 * MS, at(1995.0, -21.0), CYCLE),
            Admitted {
                act: true,
                unconfirmed: None
            }
        );
        // The reach does not grow with the time since: 200 Nm after 30 ms without a
        // frame waits for the next (a forged frame's counter makes the genuine frames
        // after it repeated, so the next one accepted may be 30 ms later).
        assert!(!act(e.admit(90 * MS, at(1995.0, 180.0), CYCLE)));
        assert_eq!(
            e.admit(120 * MS, at(1995.0, -20.0), CYCLE),
            Admitted {
                act: true,
                unconfirmed: Some((at(1995.0, 180.0), Beyond::Torque))
            }
        );
    }
}
