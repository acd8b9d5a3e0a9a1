//! Fault memory: diagnostic trouble codes with their status.
//!
//! The codes and their names are the `VAL_` table of `TCU_ActiveDtc` in the DBC
//! (generated as [`Dtc`]); this module keeps, per code, whether it is active, whether
//! it is stored, how often it occurred, and when.
use dct_core::Timestamp;
pub use dct_dbc::TcuStatusTcuActiveDtc as Dtc;

/// Status of one code.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DtcRecord {
    pub code: u16,
    pub active: bool,
    /// Stays true once the code occurred (until a clear by diagnostics, not modelled).
    pub stored: bool,
    pub occurrences: u32,
    pub first_seen: Timestamp,
    pub last_seen: Timestamp,
}

/// The fault memory.
#[derive(Debug, Clone, Default)]
pub struct DtcMemory {
    records: Vec<DtcRecord>,
    /// Codes in the order they became active (the last is reported on the bus).
    active_order: Vec<u16>,
}

impl DtcMemory {
    /// Marks `code` active at `now`; true if it was not active before.
    pub fn raise(&mut self, code: Dtc, now: Timestamp) -> bool {
        let code = u16::from(code);
        let rec = match self.records.iter_mut().position(|r| r.code == code) {
            Some(i) => &mut self.records[i],
            None => {
                self.records.push(DtcRecord {
                    code,
                    active: false,
                    stored: true,
                    occurrences: 0,
                    first_seen: now,
                    last_seen: now,
                });
                self.records.last_mut().expect("just pushed")
            }
        };
        if rec.active {
            return false;
        }
        rec.active = true;
        rec.stored = true;
        rec.occurrences = rec.occurrences.saturating_add(1);
        rec.last_seen = now;
        self.active_order.push(code);
        true
    }

    /// Marks `code` no longer active; true if it was active.
    pub fn heal(&mut self, code: Dtc, now: Timestamp) -> bool {
        let code = u16::from(code);
        let Some(rec) = self.records.iter_mut().find(|r| r.code == code && r.active) else {
            return false;
        };
        rec.active = false;
        rec.last_seen = now;
        self.active_order.retain(|c| *c != code);
        true
    }

    /// The most recently activated code still active, or 0.
    pub fn active_code(&self) -> u16 {
        self.active_order.last().copied().unwrap_or(0)
    }

    pub fn any_active(&self) -> bool {
        !self.active_order.is_empty()
    }

    pub fn is_active(&self, code: Dtc) -> bool {
        let code = u16::from(code);
        self.records.iter().any(|r| r.code == code && r.active)
    }

    pub fn records(&self) -> &[DtcRecord] {
        &self.records
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn raise_heal_and_count_occurrences() {
        let mut m = DtcMemory::default();
        let t = Duration::from_millis;
        assert!(m.raise(Dtc::PlantStatusLost, t(10)));
        assert!(!m.raise(Dtc::PlantStatusLost, t(20)), "already active");
        assert!(m.raise(Dtc::DriverInputsLost, t(30)));
        assert_eq!(m.active_code(), 0xC140);
        assert!(m.heal(Dtc::DriverInputsLost, t(40)));
        assert_eq!(m.active_code(), 0xC100);
        assert!(m.heal(Dtc::PlantStatusLost, t(50)));
        assert!(!m.any_active());
        m.raise(Dtc::PlantStatusLost, t(60));
        let r = m.records().iter().find(|r| r.code == 0xC100).unwrap();
        assert_eq!(
            (r.active, r.stored, r.occurrences, r.first_seen, r.last_seen),
            (true, true, 2, t(10), t(60))
        );
        assert_eq!(m.records().len(), 2);
    }
}
