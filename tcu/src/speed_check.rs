//! Plausibility of the speeds the plant reports (`DCT_Status`, `ENG_Status`), for the
//! frames E2E profile 1 lets through by chance: about one random frame in 1920 on an
//! ID passes its 8-bit CRC and counter window. One such frame in the middle of an
//! upshift, with the plant's own gears but other shaft speeds (or an engine speed of
//! 200 rpm), made the TCU end the shift wrongly: 0.3 s later the on-coming clutch was
//! open where it held 2227 N, and the engine 1822 rpm off (`sim/tests/forged_status.rs`).
//!
//! Two checks, from physics that no genuine frame breaks:
//! - within one `DCT_Status`: a shaft with a gear engaged turns at the final drive's
//!   output speed times that gear's overall ratio, and the vehicle at the output's speed
//!   over the tyre (the half shafts' twist apart);
//! - between `ENG_Status` frames: the crank cannot change speed faster than
//!   [`ENGINE_RATE_RPM_PER_S`]; a frame that jumps further is acted on only when the next
//!   frame confirms it.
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

/// The engine-speed check: a frame is acted on when its speed is within reach of the
/// one acted on last, or of the frame before it (two frames in a row agree).
#[derive(Debug, Clone, Default)]
pub struct EngineSpeed {
    acted: Option<(Timestamp, f64)>,
    seen: Option<(Timestamp, f64)>,
}

/// What [`EngineSpeed::admit`] decided.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Admitted {
    /// The frame is acted on.
    pub act: bool,
    /// The speed of a frame held before that this one did not confirm (a forged or
    /// corrupted frame, never acted on).
    pub unconfirmed: Option<f64>,
}

impl EngineSpeed {
    /// One `ENG_Status` frame that E2E let through, at `now`, with `rpm`.
    pub fn admit(&mut self, now: Timestamp, rpm: f64, cycle: Duration) -> Admitted {
        let reach = |(t, v): (Timestamp, f64)| {
            let dt = now.saturating_sub(t).max(cycle).as_secs_f64();
            (rpm - v).abs() <= ENGINE_RATE_RPM_PER_S * dt
        };
        let seen = self.seen.replace((now, rpm));
        let act = self.acted.is_none_or(reach) || seen.is_some_and(reach);
        let unconfirmed = seen
            .filter(|s| Some(*s) != self.acted && !reach(*s))
            .map(|(_, v)| v);
        if act {
            self.acted = Some((now, rpm));
        }
        Admitted { act, unconfirmed }
    }

    /// Forgets both (the engine's status was lost: a restarted plant's engine may be at
    /// any speed).
    pub fn forget(&mut self) {
        *self = EngineSpeed::default();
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

    #[test]
    fn an_engine_speed_jump_needs_the_next_frame() {
        let mut e = EngineSpeed::default();
        let act = |a: Admitted| a.act;
        assert!(
            act(e.admit(Duration::ZERO, 3000.0, CYCLE)),
            "the first frame"
        );
        assert!(
            act(e.admit(10 * MS, 3400.0, CYCLE)),
            "400 rpm in 10 ms: in reach"
        );
        // 200 rpm in one frame: held; the next, back at 3400, is acted on and reports it.
        assert!(!act(e.admit(20 * MS, 200.0, CYCLE)));
        assert_eq!(
            e.admit(30 * MS, 3420.0, CYCLE),
            Admitted {
                act: true,
                unconfirmed: Some(200.0)
            }
        );
        // A jump the next frame confirms: acted on at that frame, nothing reported.
        assert!(!act(e.admit(40 * MS, 1000.0, CYCLE)));
        assert_eq!(
            e.admit(50 * MS, 1010.0, CYCLE),
            Admitted {
                act: true,
                unconfirmed: None
            }
        );
        // The reach grows with the time since: 1500 rpm after 40 ms without a frame.
        assert!(act(e.admit(90 * MS, 2510.0, CYCLE)));
        // After a loss anything goes.
        e.forget();
        assert!(act(e.admit(500 * MS, 800.0, CYCLE)));
    }
}
