//! What the TCU keeps across power cycles: its non-volatile memory (NVM) image.
//!
//! The core only turns its state into an image and back ([`Nvm`]); the `tcu`
//! binary owns the file (`--nvm FILE`), writes it atomically whenever
//! [`crate::Tcu::nvm_generation`] moves, and reads it at start. Kept: the VIN and the
//! kiss point (written by UDS 0x2E) and the fault memory (each DTC's status byte, occurrence and aging
//! counters and first-failure snapshot). Not kept: everything volatile (strategy,
//! supervision, sessions, security, which faults are present now: the monitors find
//! them again, in a new operation cycle).
use crate::dtc::Snapshot;
use serde::{Deserialize, Serialize};

/// Version of the image's layout; an image of another is refused.
pub const FORMAT: u32 = 1;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoredDtc {
    /// The DBC's TCU_ActiveDtc code.
    pub code: u16,
    /// ISO 14229-1 status byte at the last write. An image of a TCU before status
    /// bytes were kept: confirmed and failed since the last clear, as it then meant,
    /// and nothing known of that cycle's tests (so it does not age the code).
    #[serde(default = "stored_before_status_bytes")]
    pub status: u8,
    pub occurrences: u32,
    #[serde(default)]
    pub aging: u8,
    pub snapshot: Option<Snapshot>,
}

fn stored_before_status_bytes() -> u8 {
    use crate::dtc::status::*;
    CONFIRMED | TEST_FAILED_SINCE_LAST_CLEAR | TEST_NOT_COMPLETED_THIS_OPERATION_CYCLE
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Nvm {
    pub format: u32,
    pub vin: String,
    /// The kiss point a tester wrote (UDS 0x2E) [rad]; none in an image from before.
    /// Left out of the file when none, so that a TCU from before still reads it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kiss_angle_rad: Option<f64>,
    /// Each clutch's kiss point as learned (UDS 0x31 LearnKissPoints) [rad], odd
    /// then even; left out when none was learned, as `kiss_angle_rad`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub learned_kiss_rad: Option<[f64; 2]>,
    /// The upshifts' torque and inertia phase times a tester wrote (UDS 0x2E) [ms];
    /// left out when none was written.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torque_phase_ms: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inertia_phase_ms: Option<f64>,
    pub dtcs: Vec<StoredDtc>,
}

/// A VIN as ISO 3779 writes it: 17 characters, digits and capitals without I, O, Q.
pub fn valid_vin(vin: &[u8]) -> bool {
    vin.len() == 17
        && vin
            .iter()
            .all(|c| (c.is_ascii_uppercase() || c.is_ascii_digit()) && !b"IOQ".contains(c))
}

impl Nvm {
    /// The image as a file holds it (JSON, so a user can read it).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut v = serde_json::to_vec_pretty(self).unwrap_or_default();
        v.push(b'\n');
        v
    }

    /// An image read back; refused (with why) if it is not one this TCU wrote.
    pub fn from_bytes(bytes: &[u8]) -> Result<Nvm, String> {
        let n: Nvm = serde_json::from_slice(bytes).map_err(|e| e.to_string())?;
        if n.format != FORMAT {
            return Err(format!("format {} (this TCU writes {FORMAT})", n.format));
        }
        if !valid_vin(n.vin.as_bytes()) {
            return Err(format!("VIN {:?} is not 17 characters of a VIN", n.vin));
        }
        let desc = dct_uds::Description::tcu();
        for (did, value, what) in [
            ("KissPointAngle", n.kiss_angle_rad, "kiss point"),
            ("TorquePhaseTime", n.torque_phase_ms, "torque phase time"),
            ("InertiaPhaseTime", n.inertia_phase_ms, "inertia phase time"),
        ] {
            let Some(v) = value else { continue };
            let range = desc.did_named(did).and_then(|d| d.write_range);
            if !range.is_some_and(|[lo, hi]| (lo..=hi).contains(&v)) {
                let unit = desc.did_named(did).map_or("", |d| d.unit.as_str());
                return Err(format!("{what} {v} {unit} outside what 0x2E writes"));
            }
        }
        // Where a motor can be: the range 0x2F may move it to.
        if let Some(k) = n.learned_kiss_rad {
            let range = dct_uds::Description::tcu()
                .did_named("Motor1Angle")
                .and_then(|d| d.io_range);
            if !k
                .iter()
                .all(|k| range.is_some_and(|[lo, hi]| (lo..=hi).contains(k)))
            {
                return Err(format!(
                    "learned kiss points {k:?} rad outside the motor's travel"
                ));
            }
        }
        let known = crate::dtc::ALL.map(u16::from);
        if let Some(d) = n.dtcs.iter().find(|d| !known.contains(&d.code)) {
            return Err(format!("unknown DTC code {:#06X}", d.code));
        }
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_image_round_trips_and_a_damaged_one_is_refused_with_why() {
        let n = Nvm {
            format: FORMAT,
            vin: "DCT0EMU0000000001".into(),
            kiss_angle_rad: Some(7.5),
            learned_kiss_rad: Some([8.61, 9.03]),
            torque_phase_ms: Some(250.0),
            inertia_phase_ms: None,
            dtcs: vec![StoredDtc {
                code: 0xC100,
                status: 0x2E,
                occurrences: 2,
                aging: 0,
                snapshot: Some(Snapshot::default()),
            }],
        };
        assert_eq!(Nvm::from_bytes(&n.to_bytes()), Ok(n.clone()));
        let text = String::from_utf8(n.to_bytes()).expect("utf-8");
        for (bad, why) in [
            (text[..text.len() / 2].to_owned(), "EOF"),
            (text.replace("\"format\": 1", "\"format\": 9"), "format 9"),
            (
                text.replace("DCT0EMU0000000001", "DCT0EMU000000000O"),
                "VIN",
            ),
            (text.replace("49408", "4660"), "unknown DTC code 0x1234"),
            (text.replace("7.5", "12.5"), "kiss point 12.5 rad outside"),
            (text.replace("9.03", "-1.0"), "outside the motor's travel"),
            (
                text.replace("250.0", "50.0"),
                "torque phase time 50 ms outside what 0x2E writes",
            ),
            ("\u{0}\u{1}garbage".to_owned(), "expected value"),
        ] {
            let e = Nvm::from_bytes(bad.as_bytes()).expect_err(why);
            assert!(e.contains(why), "{e}");
        }
    }

    #[test]
    fn an_image_without_status_bytes_reads_as_confirmed() {
        let old = br#"{"format": 1, "vin": "DCT0EMU0000000001",
            "dtcs": [{"code": 49408, "occurrences": 2, "snapshot": null}]}"#;
        let n = Nvm::from_bytes(old).expect("an image of the first format");
        assert_eq!((n.dtcs[0].status, n.dtcs[0].aging), (0x68, 0));
        // Restored, it has not aged: that cycle's tests are unknown.
        let mut tcu = crate::Tcu::default();
        tcu.restore(std::time::Duration::ZERO, &n);
        let r = tcu.dtcs().record(crate::dtc::Dtc::PlantStatusLost);
        assert_eq!(r.map(|r| (r.status, r.aging)), Some((0x68, 0)));
        // No kiss point written then: the profile's; one restored goes to the strategy.
        assert_eq!(n.kiss_angle_rad, None);
        let mut tcu2 = crate::Tcu::default();
        let written = Nvm {
            kiss_angle_rad: Some(7.5),
            learned_kiss_rad: Some([8.61, 9.03]),
            ..n.clone()
        };
        tcu2.restore(std::time::Duration::ZERO, &written);
        let cal = tcu2.strategy().calibration();
        assert_eq!(cal.kiss_angle_rad, 7.5);
        // Learned kiss points go to their clutches' fills, and back into the image.
        assert_eq!((cal.kiss(0), cal.kiss(1)), (8.61, 9.03));
        assert_eq!(tcu2.nvm().learned_kiss_rad, Some([8.61, 9.03]));
        // An image without one has no such key, as before it existed.
        assert!(!String::from_utf8_lossy(&n.to_bytes()).contains("kiss"));
        assert_eq!(
            tcu.strategy().calibration().kiss_angle_rad,
            crate::Tcu::default()
                .strategy()
                .calibration()
                .kiss_angle_rad
        );
    }

    #[test]
    fn vins_are_checked_as_iso_3779_writes_them() {
        assert!(valid_vin(b"WDB2030461A123456"));
        assert!(!valid_vin(b"WDB2030461A12345"));
        assert!(!valid_vin(b"WDB2030461A12345I"));
        assert!(!valid_vin(b"wdb2030461a123456"));
    }
}
