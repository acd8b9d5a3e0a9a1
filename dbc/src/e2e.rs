//! End-to-end protection of the frames that carry driver inputs or command clutches and gears.
//!
//! Follows AUTOSAR E2E profile 1 in its "both bytes of the data ID" variant:
//! byte 0 holds a CRC-8 SAE J1850 (polynomial 0x1D, init 0xFF, xor-out 0xFF)
//! computed over the data ID (low byte, then high byte) followed by payload bytes
//! 1..DLC-1, and a 4-bit alive counter counts 0..14 and wraps. The data ID of each
//! message is the DBC attribute `E2E_DataID`. Receivers checking these values is
//! the job of the safety layer; this module makes and verifies them.
use crc::{Crc, CRC_8_SAE_J1850};

const CRC8: Crc<u8> = Crc::<u8>::new(&CRC_8_SAE_J1850);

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
    fn crc_is_sae_j1850() {
        // Check value of CRC-8/SAE-J1850 from the CRC catalogue.
        assert_eq!(CRC8.checksum(b"123456789"), 0x4B);
        // AUTOSAR CRC library specification examples for Crc_CalculateCRC8.
        assert_eq!(CRC8.checksum(&[0x00, 0x00, 0x00, 0x00]), 0x59);
        assert_eq!(CRC8.checksum(&[0xF2, 0x01, 0x83]), 0x37);
        assert_eq!(CRC8.checksum(&[0x0F, 0xAA, 0x00, 0x55]), 0x79);
        assert_eq!(
            CRC8.checksum(&[0x33, 0x22, 0x55, 0xAA, 0xBB, 0xCC, 0xDD, 0xEE, 0xFF]),
            0xCB
        );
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
