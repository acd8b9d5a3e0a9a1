//! End-to-end protection of the frames that carry driver inputs or command clutches and gears.
//!
//! AUTOSAR E2E profile 1, DataIDMode BOTH: byte 0 holds the CRC over the data ID
//! (low byte, then high byte) followed by payload bytes 1..DLC-1, and the low nibble
//! of byte 1 holds an alive counter that counts 0..14 and wraps. The data ID of each
//! message is the DBC attribute `E2E_DataID`. The reference vectors in
//! `dbc/e2e-vectors.json` (the PRS examples and frames protected by the third-party
//! `autosar-e2e` package) are checked by the tests here and by tools/tests/test_e2e.py.
use crc::{Crc, CRC_8_GSM_A};

/// CRC-8/GSM-A (poly 0x1D, init 0x00, no xor-out), because the E2E library chains
/// `Crc_CalculateCRC8` (SAE J1850, init and xor-out 0xFF) with IsFirstCall = FALSE and
/// XORs the start and the result with 0xFF, which cancels both: the register starts
/// at 0x00 and nothing is XORed at the end.
const CRC8: Crc<u8> = Crc::<u8>::new(&CRC_8_GSM_A);

/// Largest alive counter value: profile 1 counts 0..=14 (15 is reserved).
pub const COUNTER_MAX: u8 = 14;

/// A message with an alive counter and a checksum signal.
pub trait Protected {
    const DATA_ID: u16;
    fn bytes(&self) -> &[u8];
    fn counter(&self) -> u8;
    fn set_counter(&mut self, counter: u8);
    fn checksum(&self) -> u8;
    fn set_checksum(&mut self, crc: u8);
}

/// CRC over the data ID and every payload byte but the first (which holds the CRC).
pub fn crc(data_id: u16, payload: &[u8]) -> u8 {
    let mut d = CRC8.digest();
    d.update(&data_id.to_le_bytes());
    if payload.len() > 1 {
        d.update(&payload[1..]);
    }
    d.finalize()
}

/// Sets the counter (modulo 15) and then the checksum over the final payload.
pub fn protect<M: Protected>(msg: &mut M, counter: u8) {
    msg.set_counter(counter % (COUNTER_MAX + 1));
    let c = crc(M::DATA_ID, msg.bytes());
    msg.set_checksum(c);
}

/// True when the checksum matches the payload.
pub fn verify<M: Protected>(msg: &M) -> bool {
    crc(M::DATA_ID, msg.bytes()) == msg.checksum()
}

/// The sender's alive counter: 0, 1, .., 14, 0, ..
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AliveCounter(u8);

impl AliveCounter {
    /// Returns the value to send now and advances.
    pub fn next_value(&mut self) -> u8 {
        let v = self.0;
        self.0 = if v >= COUNTER_MAX { 0 } else { v + 1 };
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::DrvInputs;

    #[test]
    fn crc_is_gsm_a() {
        // Check value of CRC-8/GSM-A in the CRC catalogue.
        assert_eq!(CRC8.checksum(b"123456789"), 0x37);
    }

    fn prs_frame(counter: u8) -> [u8; 8] {
        let mut f = [0u8; 8];
        f[1] = counter;
        f
    }

    #[test]
    fn prs_profile_1_examples() {
        // AUTOSAR E2E protocol specification, profile 1 examples: data ID 0x123,
        // DataIDMode BOTH, 8 zero bytes but the counter.
        assert_eq!(crc(0x123, &prs_frame(0)), 0xCC);
        assert_eq!(crc(0x123, &prs_frame(1)), 0x91);
    }

    /// `(data ID, frame)` pairs of `dbc/e2e-vectors.json`, section `key`.
    fn vectors(key: &str) -> Vec<(u16, Vec<u8>)> {
        let v: serde_json::Value =
            serde_json::from_str(include_str!("../e2e-vectors.json")).unwrap();
        v[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| {
                let id = u16::try_from(e["data_id"].as_u64().unwrap()).unwrap();
                let hex = e["frame"].as_str().unwrap();
                let bytes = (0..hex.len())
                    .step_by(2)
                    .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
                    .collect();
                (id, bytes)
            })
            .collect()
    }

    #[test]
    fn shared_vectors_prs_and_autosar_e2e() {
        let prs = vectors("prs");
        assert_eq!(prs.len(), 2);
        let lib = vectors("autosar_e2e");
        assert!(lib.len() >= 100, "{} vectors", lib.len());
        for (id, f) in prs.iter().chain(&lib) {
            assert_eq!(crc(*id, f), f[0], "data ID {id:#x}, frame {f:02x?}");
        }
        // The PRS frames are the ones of the test above.
        assert_eq!(prs[0], (0x123, vec![0xCC, 0, 0, 0, 0, 0, 0, 0]));
        assert_eq!(prs[1], (0x123, vec![0x91, 1, 0, 0, 0, 0, 0, 0]));
    }

    #[test]
    fn counter_is_the_low_nibble_of_byte_1() {
        // Where autosar-e2e (and the PRS) put it; the DBC must agree.
        let mut m = DrvInputs::zeroed();
        m.set_drv_selector_raw_val(0xA);
        protect(&mut m, 7);
        assert_eq!(m.raw()[1], 0xA7);
    }

    #[test]
    fn protect_then_verify_and_detect_corruption() {
        let mut m = DrvInputs::zeroed();
        m.set_drv_throttle_pedal_nearest(25.0).unwrap();
        protect(&mut m, 16);
        assert_eq!(m.drv_inputs_alive_counter_raw_val(), 1);
        assert!(verify(&m));
        let mut bad = m;
        bad.set_drv_brake_pedal_nearest(1.0).unwrap();
        assert!(!verify(&bad));
    }

    #[test]
    fn counter_wraps_after_fourteen() {
        let mut c = AliveCounter::default();
        let seq: Vec<u8> = (0..17).map(|_| c.next_value()).collect();
        assert_eq!(&seq[13..], &[13, 14, 0, 1]);
    }
}

/// What a receiver concluded about one protected frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Checksum right, counter advanced by 1..=max_delta (or first frame after a resync).
    Ok,
    /// Checksum wrong: the frame is dropped.
    WrongCrc,
    /// Same counter as the last accepted frame: a repeated (stuck) sender, dropped.
    Repeated,
    /// Counter jumped by more than the allowed gap: frames were lost, dropped; the
    /// next frame that follows this one in sequence is accepted again.
    Jump,
    /// Counter value 15, which profile 1 never sends.
    InvalidCounter,
}

impl Verdict {
    /// The verdict's name, for logs and events.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Ok => "Ok",
            Verdict::WrongCrc => "WrongCrc",
            Verdict::Repeated => "Repeated",
            Verdict::Jump => "Jump",
            Verdict::InvalidCounter => "InvalidCounter",
        }
    }
}

/// Counts of a receiver's verdicts.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct RxCounts {
    pub ok: u64,
    pub wrong_crc: u64,
    pub repeated: u64,
    pub jumps: u64,
    pub invalid_counter: u64,
}

impl RxCounts {
    /// Every frame dropped by the check.
    pub fn dropped(&self) -> u64 {
        self.wrong_crc + self.repeated + self.jumps + self.invalid_counter
    }
}

/// The receiving side of profile 1 for one message: checksum and counter sequence.
#[derive(Debug, Clone, Copy)]
pub struct Receiver {
    max_delta: u8,
    last: Option<u8>,
    counts: RxCounts,
}

/// Gap allowed between two accepted counters: one lost frame in between is tolerated
/// (delta 2), like profile 1's `MaxDeltaCounter` of 2.
pub const DEFAULT_MAX_DELTA: u8 = 2;

impl Default for Receiver {
    fn default() -> Self {
        Receiver::new(DEFAULT_MAX_DELTA)
    }
}

impl Receiver {
    pub fn new(max_delta: u8) -> Self {
        Receiver {
            max_delta: max_delta.clamp(1, COUNTER_MAX),
            last: None,
            counts: RxCounts::default(),
        }
    }

    /// Forgets the sequence, so the next correct frame is accepted whatever its counter
    /// (after a timeout, when the sender may have restarted).
    pub fn resync(&mut self) {
        self.last = None;
    }

    pub fn counts(&self) -> RxCounts {
        self.counts
    }

    /// Checks a frame and updates the sequence and the counts.
    pub fn check<M: Protected>(&mut self, msg: &M) -> Verdict {
        let v = self.judge(msg);
        match v {
            Verdict::Ok => self.counts.ok += 1,
            Verdict::WrongCrc => self.counts.wrong_crc += 1,
            Verdict::Repeated => self.counts.repeated += 1,
            Verdict::Jump => self.counts.jumps += 1,
            Verdict::InvalidCounter => self.counts.invalid_counter += 1,
        }
        v
    }

    fn judge<M: Protected>(&mut self, msg: &M) -> Verdict {
        if !verify(msg) {
            return Verdict::WrongCrc;
        }
        let c = msg.counter();
        if c > COUNTER_MAX {
            return Verdict::InvalidCounter;
        }
        let Some(last) = self.last else {
            self.last = Some(c);
            return Verdict::Ok;
        };
        let delta = (c + COUNTER_MAX + 1 - last) % (COUNTER_MAX + 1);
        self.last = Some(c);
        match delta {
            0 => Verdict::Repeated,
            d if d <= self.max_delta => Verdict::Ok,
            _ => Verdict::Jump,
        }
    }
}

#[cfg(test)]
mod receiver_tests {
    use super::*;
    use crate::DrvInputs;

    fn frame(counter: u8) -> DrvInputs {
        let mut m = DrvInputs::zeroed();
        protect(&mut m, counter);
        m
    }

    #[test]
    fn accepts_a_sequence_with_one_lost_frame_and_wraps() {
        let mut r = Receiver::default();
        for c in [13, 14, 0, 2, 3] {
            assert_eq!(r.check(&frame(c)), Verdict::Ok, "counter {c}");
        }
        assert_eq!(r.counts().ok, 5);
    }

    #[test]
    fn drops_repeats_jumps_and_bad_crcs_then_resumes() {
        let mut r = Receiver::default();
        assert_eq!(r.check(&frame(5)), Verdict::Ok);
        assert_eq!(r.check(&frame(5)), Verdict::Repeated);
        assert_eq!(r.check(&frame(9)), Verdict::Jump);
        assert_eq!(
            r.check(&frame(10)),
            Verdict::Ok,
            "in sequence again after the jump"
        );
        let mut bad = frame(11);
        bad.set_drv_brake_pedal_raw_val(3);
        assert_eq!(r.check(&bad), Verdict::WrongCrc);
        assert_eq!(r.check(&frame(11)), Verdict::Ok);
        let mut fifteen = frame(0);
        fifteen.set_drv_inputs_alive_counter_raw_val(15);
        fifteen.set_drv_inputs_checksum_raw_val(crc(DrvInputs::E2E_DATA_ID, fifteen.raw()));
        assert_eq!(r.check(&fifteen), Verdict::InvalidCounter);
        let c = r.counts();
        assert_eq!(
            (
                c.ok,
                c.repeated,
                c.jumps,
                c.wrong_crc,
                c.invalid_counter,
                c.dropped()
            ),
            (3, 1, 1, 1, 1, 4)
        );
    }
}
