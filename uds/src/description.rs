//! `diagnostics.toml` as Rust values, checked once when it is read.
use serde::Deserialize;
use std::fmt;
use std::time::Duration;

/// The TCU's description, embedded at build time.
const TCU_DESCRIPTION: &str = include_str!("../diagnostics.toml");

/// Why a description was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DescriptionError(pub String);

impl fmt::Display for DescriptionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "diagnostic description: {}", self.0)
    }
}

impl std::error::Error for DescriptionError {}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Timing {
    p2_ms: u16,
    p2_star_ms: u32,
    s3_ms: u64,
}

#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Session {
    pub id: u8,
    pub name: String,
    /// Why the session is refused (NRC 0x22), if it is.
    #[serde(default)]
    pub refused: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Service {
    pub id: u8,
    pub name: String,
    pub sessions: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SecurityLevel {
    /// requestSeed's sub-function (odd); sendKey is `id + 1`.
    pub id: u8,
    pub name: String,
    pub seed_bytes: u8,
    pub key_mask: u32,
    pub key_rotate: u32,
    pub max_attempts: u8,
    pub delay_ms: u64,
}

impl SecurityLevel {
    /// The key of `seed`: `rotate_left(seed ^ key_mask, key_rotate)` on the seed's width.
    pub fn key(&self, seed: u32) -> u32 {
        let bits = 8 * u32::from(self.seed_bytes);
        let mask = if bits == 32 {
            u32::MAX
        } else {
            (1 << bits) - 1
        };
        let x = (seed ^ self.key_mask) & mask;
        let r = self.key_rotate % bits;
        if r == 0 {
            x
        } else {
            ((x << r) | (x >> (bits - r))) & mask
        }
    }

    pub fn delay(&self) -> Duration {
        Duration::from_millis(self.delay_ms)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DidKind {
    Ascii,
    Uint,
    Sint,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Did {
    pub id: u16,
    pub name: String,
    pub kind: DidKind,
    pub bytes: u8,
    #[serde(default = "one")]
    pub scale: f64,
    #[serde(default)]
    pub offset: f64,
    #[serde(default)]
    pub unit: String,
    pub read: Vec<String>,
    /// Sessions in which 0x2E may write it (none: read-only).
    #[serde(default)]
    pub write: Vec<String>,
    /// The security level (requestSeed sub-function) a write needs unlocked.
    #[serde(default)]
    pub write_security: Option<u8>,
    /// The values 0x2E may write to a numeric DID, in its unit.
    #[serde(default)]
    pub write_range: Option<[f64; 2]>,
    /// Sessions in which 0x2F controls it (none: not controllable).
    #[serde(default)]
    pub io_control: Vec<String>,
    /// The security level 0x2F needs unlocked.
    #[serde(default)]
    pub io_security: Option<u8>,
    /// The range a shortTermAdjustment may ask for, in the DID's unit.
    #[serde(default)]
    pub io_range: Option<[f64; 2]>,
}

fn one() -> f64 {
    1.0
}

/// `raw` to the nearest integer, saturated to a `bytes`-byte integer (signed or not),
/// big-endian; NaN gives 0. The one encoding of DIDs and OBD PIDs.
pub(crate) fn encode_raw(raw: f64, signed: bool, bytes: u8) -> Vec<u8> {
    let bits = 8 * u32::from(bytes);
    let (lo, hi) = if signed {
        (
            -(2f64.powi(bits as i32 - 1)),
            2f64.powi(bits as i32 - 1) - 1.0,
        )
    } else {
        (0.0, 2f64.powi(bits as i32) - 1.0)
    };
    let raw = raw.round();
    let raw = if raw.is_nan() { 0.0 } else { raw.clamp(lo, hi) } as i64;
    raw.to_be_bytes()[8 - usize::from(bytes)..].to_vec()
}

impl Did {
    /// The DID's bytes for a physical `value` (numeric kinds): nearest raw value,
    /// saturated to the integer's range; NaN gives 0.
    pub fn encode_number(&self, value: f64) -> Vec<u8> {
        let raw = (value - self.offset) / self.scale;
        encode_raw(raw, self.kind == DidKind::Sint, self.bytes)
    }

    /// The physical value of the DID's bytes (numeric kinds; `None` for another length).
    pub fn decode_number(&self, data: &[u8]) -> Option<f64> {
        if data.len() != usize::from(self.bytes) || self.kind == DidKind::Ascii {
            return None;
        }
        let mut be = [0u8; 8];
        be[8 - data.len()..].copy_from_slice(data);
        let raw = u64::from_be_bytes(be);
        let raw = if self.kind == DidKind::Sint {
            // Sign-extended from the DID's width.
            let shift = 64 - 8 * data.len() as u32;
            ((raw << shift) as i64 >> shift) as f64
        } else {
            raw as f64
        };
        Some(raw * self.scale + self.offset)
    }

    /// `text` as the DID's bytes: cut or padded with spaces to its length.
    pub fn encode_ascii(&self, text: &[u8]) -> Vec<u8> {
        let mut v: Vec<u8> = text.iter().copied().take(usize::from(self.bytes)).collect();
        v.resize(usize::from(self.bytes), b' ');
        v
    }
}

#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dtc {
    /// The 3-byte DTC number.
    pub number: u32,
    /// The application's name for it.
    pub name: String,
    /// What sets it.
    pub monitor: String,
}

#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SnapshotRecord {
    pub record: u8,
    /// Names of DIDs of the description, in the record's order.
    pub dids: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExtendedDataRecord {
    pub record: u8,
    pub name: String,
    pub bytes: u8,
}

/// How an OBD-II service 01 PID encodes its value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObdKind {
    /// `bytes` bytes big-endian, raw = value / scale.
    Uint,
    /// PID A4: support bits, the forward gear, the ratio x 1000.
    Gear,
}

/// An OBD-II service 01 PID and the DID whose value it carries.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObdPid {
    pub id: u8,
    pub name: String,
    pub did: String,
    pub kind: ObdKind,
    #[serde(default = "one_byte")]
    pub bytes: u8,
    #[serde(default = "one")]
    pub scale: f64,
    /// kind "gear": the DID of the gear's ratio.
    #[serde(default)]
    pub ratio_did: Option<String>,
}

/// A routine of 0x31 RoutineControl.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Routine {
    /// The 2-byte routineIdentifier.
    pub id: u16,
    pub name: String,
    /// Sessions in which it may be started, stopped and asked for results.
    pub sessions: Vec<String>,
    /// The security level (requestSeed sub-function) it needs unlocked.
    #[serde(default)]
    pub security: Option<u8>,
    /// The DIDs whose values follow the status byte in its routineStatusRecord.
    #[serde(default)]
    pub results: Vec<String>,
}

fn one_byte() -> u8 {
    1
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct Obd {
    #[serde(default)]
    services: Vec<u8>,
    #[serde(default)]
    pid: Vec<ObdPid>,
}

/// The OBD-II services this server answers.
pub const OBD_SERVICES: [u8; 4] = [0x01, 0x03, 0x07, 0x0A];

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Reset {
    hard_silence_ms: u64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct FaultMemory {
    aging_cycles: u8,
    memory_selection: u8,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    timing: Timing,
    reset: Reset,
    fault_memory: FaultMemory,
    session: Vec<Session>,
    service: Vec<Service>,
    security_level: Vec<SecurityLevel>,
    did: Vec<Did>,
    snapshot: SnapshotRecord,
    extended_data: Vec<ExtendedDataRecord>,
    dtc: Vec<Dtc>,
    #[serde(default)]
    obd: Obd,
    #[serde(default)]
    routine: Vec<Routine>,
}

/// A checked diagnostic description.
#[derive(Debug, Clone)]
pub struct Description {
    pub p2: Duration,
    pub p2_star: Duration,
    pub s3: Duration,
    /// How long a hard reset keeps the ECU silent.
    pub hard_reset_silence: Duration,
    /// Operation cycles tested without a failure after which a confirmed DTC ages out.
    pub aging_cycles: u8,
    /// The DTC memory's number for 0x14's MemorySelection.
    pub memory_selection: u8,
    pub sessions: Vec<Session>,
    pub services: Vec<Service>,
    pub security_levels: Vec<SecurityLevel>,
    pub dids: Vec<Did>,
    pub snapshot: SnapshotRecord,
    pub extended_data: Vec<ExtendedDataRecord>,
    pub dtcs: Vec<Dtc>,
    /// The OBD-II services answered (some of [`OBD_SERVICES`]), and service 01's PIDs.
    pub obd_services: Vec<u8>,
    pub obd_pids: Vec<ObdPid>,
    pub routines: Vec<Routine>,
}

impl Description {
    /// The TCU's description (`uds/diagnostics.toml`). It is checked by a test, so
    /// this does not fail at run time.
    pub fn tcu() -> Description {
        match Description::parse(TCU_DESCRIPTION) {
            Ok(d) => d,
            Err(e) => panic!("uds/diagnostics.toml (embedded): {e}"),
        }
    }

    /// Parses and checks a description.
    pub fn parse(text: &str) -> Result<Description, DescriptionError> {
        let raw: Raw = toml::from_str(text).map_err(|e| DescriptionError(e.to_string()))?;
        let d = Description {
            p2: Duration::from_millis(u64::from(raw.timing.p2_ms)),
            p2_star: Duration::from_millis(u64::from(raw.timing.p2_star_ms)),
            s3: Duration::from_millis(raw.timing.s3_ms),
            hard_reset_silence: Duration::from_millis(raw.reset.hard_silence_ms),
            aging_cycles: raw.fault_memory.aging_cycles,
            memory_selection: raw.fault_memory.memory_selection,
            sessions: raw.session,
            services: raw.service,
            security_levels: raw.security_level,
            dids: raw.did,
            snapshot: raw.snapshot,
            extended_data: raw.extended_data,
            dtcs: raw.dtc,
            obd_services: raw.obd.services,
            obd_pids: raw.obd.pid,
            routines: raw.routine,
        };
        d.check()?;
        Ok(d)
    }

    fn check(&self) -> Result<(), DescriptionError> {
        let err = |m: String| Err(DescriptionError(m));
        if self.session(0x01).is_none() {
            return err("no default session (0x01)".into());
        }
        if !self.p2_star.as_millis().is_multiple_of(10) || self.p2_star.as_millis() / 10 > 0xFFFF {
            return err("p2_star_ms must be a multiple of 10 ms up to 655350".into());
        }
        let known = |s: &String| self.sessions.iter().any(|x| &x.name == s);
        for s in &self.services {
            if let Some(bad) = s.sessions.iter().find(|s| !known(s)) {
                return err(format!("service 0x{:02X}: unknown session {bad:?}", s.id));
            }
        }
        for l in &self.security_levels {
            if l.id % 2 == 0 || l.id > 0x7D || !(1..=4).contains(&l.seed_bytes) {
                return err(format!(
                    "security level 0x{:02X}: odd id up to 0x7D and 1..4 seed bytes",
                    l.id
                ));
            }
            if l.max_attempts == 0 {
                return err(format!("security level 0x{:02X}: max_attempts 0", l.id));
            }
        }
        for d in &self.dids {
            self.check_did(d)?;
        }
        let snap = &self.snapshot;
        if let Some(bad) = snap.dids.iter().find(|n| self.did_named(n).is_none()) {
            return err(format!("snapshot: no DID named {bad:?}"));
        }
        if matches!(snap.record, 0x00 | 0xFF) {
            return err("snapshot record number 0x00 and 0xFF are reserved".into());
        }
        let ext = &self.extended_data;
        if ext
            .iter()
            .any(|e| matches!(e.record, 0x00 | 0xFE | 0xFF) || !(1..=4).contains(&e.bytes))
        {
            return err("extended data: records 0x01..0xFD of 1 to 4 bytes".into());
        }
        if self.dtcs.iter().any(|d| d.number >= 0xFF_FFFF) {
            return err("a DTC number is not 3 bytes (or is the group FFFFFF)".into());
        }
        if self.aging_cycles == 0 {
            return err("fault_memory.aging_cycles: at least 1".into());
        }
        let twice = |mut v: Vec<String>| {
            v.sort_unstable();
            v.windows(2).any(|w| w[0] == w[1])
        };
        if twice(self.services.iter().map(|s| s.id.to_string()).collect()) {
            return err("a service listed twice".into());
        }
        if twice(self.dids.iter().map(|d| d.id.to_string()).collect()) {
            return err("two DIDs with one id".into());
        }
        if twice(self.sessions.iter().map(|s| s.id.to_string()).collect())
            || twice(self.sessions.iter().map(|s| s.name.clone()).collect())
            || twice(
                self.security_levels
                    .iter()
                    .map(|l| l.id.to_string())
                    .collect(),
            )
            || twice(self.dids.iter().map(|d| d.name.clone()).collect())
            || twice(self.dtcs.iter().map(|d| d.number.to_string()).collect())
            || twice(self.dtcs.iter().map(|d| d.name.clone()).collect())
            || twice(
                self.extended_data
                    .iter()
                    .map(|e| e.record.to_string())
                    .collect(),
            )
        {
            return err(
                "a session, security level, DID name, DTC or extended data record twice".into(),
            );
        }
        self.check_obd()?;
        self.check_routines()?;
        if self.snapshot.dids.len() > 255 {
            return err("more than 255 DIDs in the snapshot record".into());
        }
        Ok(())
    }

    fn check_did(&self, d: &Did) -> Result<(), DescriptionError> {
        let err = |m: String| Err(DescriptionError(m));
        let known = |s: &String| self.sessions.iter().any(|x| &x.name == s);
        if let Some(bad) = d.read.iter().chain(&d.write).find(|s| !known(s)) {
            return err(format!("DID 0x{:04X}: unknown session {bad:?}", d.id));
        }
        let ok = match d.kind {
            DidKind::Ascii => d.bytes > 0,
            _ => (1..=4).contains(&d.bytes) && d.scale > 0.0 && d.scale.is_finite(),
        };
        if !ok {
            return err(format!("DID 0x{:04X}: bad length or scale", d.id));
        }
        if d.write_security
            .is_some_and(|l| self.security_level(l).is_none())
        {
            return err(format!("DID 0x{:04X}: no such write_security level", d.id));
        }
        let numeric = d.kind != DidKind::Ascii;
        if numeric && !d.write.is_empty() && !d.write_range.is_some_and(|[lo, hi]| lo < hi) {
            return err(format!(
                "DID 0x{:04X}: a written number needs a write_range lo < hi",
                d.id
            ));
        }
        if let Some(bad) = d.io_control.iter().find(|s| !known(s)) {
            return err(format!(
                "DID 0x{:04X}: unknown io_control session {bad:?}",
                d.id
            ));
        }
        let range_ok = d.io_range.is_some_and(|[lo, hi]| lo < hi);
        if !d.io_control.is_empty() && (d.kind == DidKind::Ascii || !range_ok) {
            return err(format!(
                "DID 0x{:04X}: io_control needs a number and an io_range lo < hi",
                d.id
            ));
        }
        if d.io_security
            .is_some_and(|l| self.security_level(l).is_none())
        {
            return err(format!("DID 0x{:04X}: no such io_security level", d.id));
        }
        Ok(())
    }

    fn check_obd(&self) -> Result<(), DescriptionError> {
        let err = |m: String| Err(DescriptionError(m));
        if let Some(s) = self.obd_services.iter().find(|s| !OBD_SERVICES.contains(s)) {
            return err(format!(
                "obd: service 0x{s:02X} is not one of {OBD_SERVICES:02X?}"
            ));
        }
        if !self.obd_pids.is_empty() && !self.obd_services.contains(&0x01) {
            return err("obd: PIDs without service 01".into());
        }
        for p in &self.obd_pids {
            let e = |m: &str| err(format!("obd PID 0x{:02X}: {m}", p.id));
            if p.id % 0x20 == 0 {
                return e("the PIDs-supported PIDs (00, 20, ...) follow from the list");
            }
            if self.did_named(&p.did).is_none() {
                return e("no such did");
            }
            match p.kind {
                ObdKind::Uint
                    if !((1..=4).contains(&p.bytes) && p.scale > 0.0 && p.scale.is_finite()) =>
                {
                    return e("bad length or scale");
                }
                ObdKind::Gear
                    if p.ratio_did
                        .as_deref()
                        .and_then(|d| self.did_named(d))
                        .is_none() =>
                {
                    return e("kind gear needs a ratio_did");
                }
                _ => {}
            }
            if self.obd_pids.iter().filter(|q| q.id == p.id).count() > 1 {
                return e("listed twice");
            }
        }
        Ok(())
    }

    fn check_routines(&self) -> Result<(), DescriptionError> {
        let known = |s: &String| self.sessions.iter().any(|x| &x.name == s);
        for r in &self.routines {
            let e = |m: String| Err(DescriptionError(format!("routine 0x{:04X}: {m}", r.id)));
            if let Some(bad) = r.sessions.iter().find(|s| !known(s)) {
                return e(format!("unknown session {bad:?}"));
            }
            if r.security.is_some_and(|l| self.security_level(l).is_none()) {
                return e("no such security level".into());
            }
            let numeric = |n: &String| self.did_named(n).is_some_and(|d| d.kind != DidKind::Ascii);
            if let Some(bad) = r.results.iter().find(|n| !numeric(n)) {
                return e(format!("result {bad:?} is not a numeric DID"));
            }
            if self.routines.iter().filter(|q| q.id == r.id).count() > 1 {
                return e("listed twice".into());
            }
        }
        Ok(())
    }

    /// The routine `id`, if described.
    pub fn routine(&self, id: u16) -> Option<&Routine> {
        self.routines.iter().find(|r| r.id == id)
    }

    /// The service 01 PID `id`, if served.
    pub fn obd_pid(&self, id: u8) -> Option<&ObdPid> {
        self.obd_pids.iter().find(|p| p.id == id)
    }

    pub fn session(&self, id: u8) -> Option<&Session> {
        self.sessions.iter().find(|s| s.id == id)
    }

    pub fn service(&self, id: u8) -> Option<&Service> {
        self.services.iter().find(|s| s.id == id)
    }

    pub fn did(&self, id: u16) -> Option<&Did> {
        self.dids.iter().find(|d| d.id == id)
    }

    pub fn did_named(&self, name: &str) -> Option<&Did> {
        self.dids.iter().find(|d| d.name == name)
    }

    pub fn security_level(&self, request_seed: u8) -> Option<&SecurityLevel> {
        self.security_levels.iter().find(|l| l.id == request_seed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tcu_description_parses_and_passes_its_checks() {
        let d = Description::parse(TCU_DESCRIPTION).expect("diagnostics.toml");
        assert_eq!(d.s3, Duration::from_secs(5));
        assert!(d.did(0xF190).is_some());
        assert_eq!(d.dtcs.len(), 5);
    }

    #[test]
    fn a_description_with_an_unknown_session_is_refused() {
        let bad = TCU_DESCRIPTION.replace("read = [\"default\", \"extended\"]", "read = [\"x\"]");
        let e = Description::parse(&bad).expect_err("unknown session");
        assert!(e.0.contains("unknown session \"x\""), "{e}");
        for (from, to, why) in [
            (
                "aging_cycles = 3",
                "aging_cycles = 0",
                "aging_cycles: at least 1",
            ),
            ("id = 0xF18C", "id = 0xF190", "two DIDs with one id"),
            ("id = 0x0D\n", "id = 0x20\n", "PIDs-supported PIDs"),
            ("id = 0x0D\n", "id = 0x0C\n", "listed twice"),
            ("did = \"VehicleSpeed\"", "did = \"Nope\"", "no such did"),
            (
                "services = [0x01, 0x03",
                "services = [0x02, 0x03",
                "not one of",
            ),
            (
                "ratio_did = \"GearRatio\"",
                "",
                "kind gear needs a ratio_did",
            ),
            (
                "io_range = [0.0, 36.0]",
                "io_range = [36.0, 0.0]",
                "io_range lo < hi",
            ),
            (
                "io_control = [\"extended\"]",
                "io_control = [\"x\"]",
                "unknown io_control session",
            ),
            (
                "io_security = 0x01",
                "io_security = 0x03",
                "no such io_security level",
            ),
        ] {
            let bad = TCU_DESCRIPTION.replace(from, to);
            let e = Description::parse(&bad).expect_err(why);
            assert!(e.0.contains(why), "{e}");
        }
    }

    #[test]
    fn numbers_encode_to_the_nearest_raw_value_and_saturate() {
        let d = Description::tcu();
        let rpm = d.did(0x0110).expect("EngineSpeed");
        assert_eq!(rpm.encode_number(2000.1), vec![0x1F, 0x40]); // 8000 * 0.25 rpm
        assert_eq!(rpm.encode_number(1e9), vec![0xFF, 0xFF]);
        assert_eq!(rpm.encode_number(-5.0), vec![0x00, 0x00]);
        let torque = d.did(0x0111).expect("EngineTorque");
        assert_eq!(
            torque.encode_number(-12.34),
            (-123i16).to_be_bytes().to_vec()
        );
        assert_eq!(torque.encode_number(f64::NAN), vec![0, 0]);
    }

    #[test]
    fn the_key_is_the_rotated_xor_of_the_seed() {
        let d = Description::tcu();
        let l = d.security_level(0x01).expect("level 1");
        // seed ^ mask = 0x5AC317E9 ^ 0x12345678 = 0x48F74191; rotated left by 7
        let x: u32 = 0x1234_5678 ^ 0x5AC3_17E9;
        assert_eq!(x, 0x48F7_4191);
        assert_eq!(l.key(0x1234_5678), x.rotate_left(7));
        assert_eq!(l.key(0x1234_5678), 0x7BA0_C8A4);
    }
}
