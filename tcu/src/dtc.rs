//! Fault memory: diagnostic trouble codes with their status.
//!
//! The codes and their names are the `VAL_` table of `TCU_ActiveDtc` in the DBC
//! (generated as [`Dtc`]); this module keeps, per code, whether it is active, whether
//! it is stored, how often it occurred, and when.
use crate::strategy::{Inputs, Outputs};
use dct_core::Timestamp;
pub use dct_dbc::TcuStatusTcuActiveDtc as Dtc;
pub use dct_uds::status;

/// Every code of the DBC's table (a test keeps it complete against the description).
pub const ALL: [Dtc; 5] = [
    Dtc::NvmCorrupt,
    Dtc::ActuatorSelfTestFailed,
    Dtc::PlantStatusLost,
    Dtc::DriverInputsLost,
    Dtc::GearImplausible,
];

/// The code whose name in the DBC's table is `name` (the diagnostic description
/// names DTCs so).
pub fn named(name: &str) -> Option<Dtc> {
    ALL.into_iter().find(|c| format!("{c:?}") == name)
}

/// What the TCU saw when a code first failed (since the last clear): the DTC
/// snapshot record of ReadDTCInformation 0x04.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Snapshot {
    pub vehicle_kmh: f64,
    pub gear_actual: u8,
    /// `TCU_ShiftPhase` raw value.
    pub phase: u8,
    pub at: Timestamp,
}

/// A monitor's verdict on one DTC's test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Test {
    Passed,
    /// Failed; `Snapshot` is what the TCU sees now (kept if it is the first failure
    /// since the last clear).
    Failed(Snapshot),
}

/// What a test result changed that the TCU reports as an event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Change {
    /// testFailed went 0 -> 1 (the `occurrences`th time since the last clear).
    Raised { occurrences: u32 },
    /// testFailed went 1 -> 0.
    Healed,
}

impl Snapshot {
    /// What the TCU sees at `now`.
    pub fn of(inputs: &Inputs, outputs: &Outputs, now: Timestamp) -> Snapshot {
        Snapshot {
            vehicle_kmh: inputs.vehicle_kmh,
            gear_actual: outputs.gear_actual,
            phase: outputs.phase.raw(),
            at: now,
        }
    }
}

/// Status of one code.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DtcRecord {
    pub code: u16,
    /// ISO 14229-1 status byte ([`status`] bits).
    pub status: u8,
    /// testFailed 0 -> 1 transitions since the last clear.
    pub occurrences: u32,
    /// Operation cycles ended tested and passed since it last failed, while confirmed.
    pub aging: u8,
    pub first_seen: Timestamp,
    pub last_seen: Timestamp,
    pub snapshot: Option<Snapshot>,
}

/// Status of a code nobody tested since the memory was new or cleared.
const CLEARED: u8 =
    status::TEST_NOT_COMPLETED_SINCE_LAST_CLEAR | status::TEST_NOT_COMPLETED_THIS_OPERATION_CYCLE;

impl DtcRecord {
    fn cleared(code: u16) -> DtcRecord {
        DtcRecord {
            code,
            status: CLEARED,
            occurrences: 0,
            aging: 0,
            first_seen: Timestamp::ZERO,
            last_seen: Timestamp::ZERO,
            snapshot: None,
        }
    }

    pub fn has(&self, bit: u8) -> bool {
        self.status & bit != 0
    }

    /// Failing now.
    pub fn active(&self) -> bool {
        self.has(status::TEST_FAILED)
    }

    /// Stored: confirmed (until a clear or aging).
    pub fn stored(&self) -> bool {
        self.has(status::CONFIRMED)
    }
}

/// The fault memory: one record per code of [`ALL`], its status driven by the
/// monitors' test results ([`DtcMemory::report`]) and the operation cycles, as
/// ISO 14229-1 Annex D describes (the description's `[fault_memory]` documents it).
#[derive(Debug, Clone)]
pub struct DtcMemory {
    records: Vec<DtcRecord>,
    aging_cycles: u8,
    /// Codes in the order they became active (the last is reported on the bus).
    active_order: Vec<u16>,
    /// Counts every change of what is persisted (records, counts, snapshots), so the
    /// owner of the non-volatile memory knows when to write it.
    generation: u64,
    /// Codes whose testFailed a clear or a new operation cycle ended (no monitor's
    /// result did), for the owner's events ([`DtcMemory::take_ended`]).
    ended: Vec<u16>,
}

impl Default for DtcMemory {
    fn default() -> Self {
        DtcMemory::new(dct_uds::Description::tcu().aging_cycles)
    }
}

impl DtcMemory {
    /// A new (or cleared) memory; a confirmed code ages out after `aging_cycles`
    /// clean operation cycles.
    pub fn new(aging_cycles: u8) -> DtcMemory {
        DtcMemory {
            records: ALL
                .iter()
                .map(|c| DtcRecord::cleared(u16::from(*c)))
                .collect(),
            aging_cycles,
            active_order: Vec::new(),
            generation: 0,
            ended: Vec::new(),
        }
    }

    fn record_mut(&mut self, code: u16) -> Option<&mut DtcRecord> {
        self.records.iter_mut().find(|r| r.code == code)
    }

    /// The record of `code`.
    pub fn record(&self, code: Dtc) -> Option<&DtcRecord> {
        let code = u16::from(code);
        self.records.iter().find(|r| r.code == code)
    }

    /// A monitor's result for `code` at `now`; what it changed that is worth an event.
    pub fn report(&mut self, code: Dtc, test: Test, now: Timestamp) -> Option<Change> {
        use status::*;
        let code = u16::from(code);
        let rec = self.record_mut(code)?;
        // testFailed and the warning indicator are not worth a write: a restore
        // begins a new cycle, which clears them.
        let kept = |status: u8| status & !(TEST_FAILED | WARNING_INDICATOR_REQUESTED);
        let before = (kept(rec.status), rec.snapshot.is_some());
        let was_failed = rec.active();
        rec.status &=
            !(TEST_NOT_COMPLETED_SINCE_LAST_CLEAR | TEST_NOT_COMPLETED_THIS_OPERATION_CYCLE);
        let change = match test {
            Test::Passed => {
                rec.status &= !(TEST_FAILED | WARNING_INDICATOR_REQUESTED);
                was_failed.then_some(Change::Healed)
            }
            Test::Failed(snapshot) => {
                rec.status |= TEST_FAILED
                    | TEST_FAILED_THIS_OPERATION_CYCLE
                    | PENDING
                    | CONFIRMED
                    | TEST_FAILED_SINCE_LAST_CLEAR
                    | WARNING_INDICATOR_REQUESTED;
                rec.aging = 0;
                if was_failed {
                    None
                } else {
                    if rec.occurrences == 0 {
                        rec.first_seen = now;
                    }
                    rec.occurrences = rec.occurrences.saturating_add(1);
                    rec.last_seen = now;
                    rec.snapshot.get_or_insert(snapshot);
                    Some(Change::Raised {
                        occurrences: rec.occurrences,
                    })
                }
            }
        };
        if matches!(change, Some(Change::Healed)) {
            rec.last_seen = now;
        }
        let raised = matches!(change, Some(Change::Raised { .. }));
        if (kept(rec.status), rec.snapshot.is_some()) != before || raised {
            self.generation += 1;
        }
        match change {
            Some(Change::Raised { .. }) => self.active_order.push(code),
            Some(Change::Healed) => self.active_order.retain(|c| *c != code),
            None => {}
        }
        change
    }

    /// The most recently activated code still active, or 0.
    pub fn active_code(&self) -> u16 {
        self.active_order.last().copied().unwrap_or(0)
    }

    pub fn any_active(&self) -> bool {
        !self.active_order.is_empty()
    }

    pub fn is_active(&self, code: Dtc) -> bool {
        self.record(code).is_some_and(DtcRecord::active)
    }

    pub fn records(&self) -> &[DtcRecord] {
        &self.records
    }

    /// The end of one operation cycle and the start of the next (an ECU reset, or
    /// a power-on after [`DtcMemory::restore`]): a code tested and never failed in
    /// the cycle that ends is no longer pending and, if confirmed, ages by one (out at
    /// `aging_cycles`); then every test starts over, not completed and not failed.
    pub fn new_operation_cycle(&mut self) {
        use status::*;
        self.ended.append(&mut self.active_order);
        for r in &mut self.records {
            let tested = !r.has(TEST_NOT_COMPLETED_THIS_OPERATION_CYCLE);
            if tested && !r.has(TEST_FAILED_THIS_OPERATION_CYCLE) {
                r.status &= !PENDING;
                if r.stored() {
                    r.aging = r.aging.saturating_add(1);
                    if r.aging >= self.aging_cycles {
                        r.status &= !CONFIRMED;
                        r.aging = 0;
                        r.occurrences = 0;
                        r.snapshot = None;
                    }
                }
            }
            r.status &=
                !(TEST_FAILED | TEST_FAILED_THIS_OPERATION_CYCLE | WARNING_INDICATOR_REQUESTED);
            r.status |= TEST_NOT_COMPLETED_THIS_OPERATION_CYCLE;
        }
        self.generation += 1;
    }

    /// Changes so far of what is persisted.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// The memory as a previous operation cycle left it (its records as persisted),
    /// and the start of a new cycle. Codes `records` does not name are as cleared.
    pub fn restore(&mut self, records: impl IntoIterator<Item = DtcRecord>) {
        self.records = ALL
            .iter()
            .map(|c| DtcRecord::cleared(u16::from(*c)))
            .collect();
        for r in records {
            if let Some(mine) = self.record_mut(r.code) {
                *mine = r;
            }
        }
        self.new_operation_cycle();
    }

    /// ClearDiagnosticInformation of every code (`None`) or one: as new, until its
    /// monitor reports again (one still failing fails again at its next test).
    pub fn clear(&mut self, code: Option<u16>) {
        self.generation += 1;
        for r in &mut self.records {
            if code.is_none_or(|c| c == r.code) {
                *r = DtcRecord::cleared(r.code);
            }
        }
        let records = &self.records;
        let (still, ended): (Vec<u16>, Vec<u16>) = (self.active_order.iter())
            .partition(|c| records.iter().any(|r| r.code == **c && r.active()));
        self.active_order = still;
        self.ended.extend(ended);
    }

    /// The codes whose testFailed a clear or a new operation cycle ended since the
    /// last call, in the order they had become active.
    pub fn take_ended(&mut self) -> Vec<u16> {
        std::mem::take(&mut self.ended)
    }

    /// Operation cycles after which a confirmed code ages out.
    pub fn aging_cycles(&self) -> u8 {
        self.aging_cycles
    }
}

#[cfg(test)]
mod tests {
    use super::status::*;
    use super::*;
    use std::time::Duration;

    fn t(ms: u64) -> Timestamp {
        Duration::from_millis(ms)
    }

    fn failed(at: u64) -> Test {
        Test::Failed(Snapshot {
            at: t(at),
            ..Snapshot::default()
        })
    }

    fn status(m: &DtcMemory, code: Dtc) -> u8 {
        m.record(code).map_or(0, |r| r.status)
    }

    #[test]
    fn failures_and_passes_drive_the_status_byte_and_the_occurrences() {
        let mut m = DtcMemory::new(3);
        assert_eq!(status(&m, Dtc::PlantStatusLost), 0x50, "never tested");
        assert_eq!(m.report(Dtc::PlantStatusLost, Test::Passed, t(5)), None);
        assert_eq!(status(&m, Dtc::PlantStatusLost), 0x00);
        assert_eq!(
            m.report(Dtc::PlantStatusLost, failed(10), t(10)),
            Some(Change::Raised { occurrences: 1 })
        );
        assert_eq!(m.report(Dtc::PlantStatusLost, failed(20), t(20)), None);
        assert_eq!(
            status(&m, Dtc::PlantStatusLost),
            TEST_FAILED
                | TEST_FAILED_THIS_OPERATION_CYCLE
                | PENDING
                | CONFIRMED
                | TEST_FAILED_SINCE_LAST_CLEAR
                | WARNING_INDICATOR_REQUESTED
        );
        m.report(Dtc::DriverInputsLost, failed(30), t(30));
        assert_eq!(m.active_code(), 0xC140);
        assert_eq!(
            m.report(Dtc::DriverInputsLost, Test::Passed, t(40)),
            Some(Change::Healed)
        );
        assert_eq!(m.active_code(), 0xC100);
        m.report(Dtc::PlantStatusLost, Test::Passed, t(50));
        assert!(!m.any_active());
        assert_eq!(status(&m, Dtc::PlantStatusLost), 0x2E);
        m.report(Dtc::PlantStatusLost, failed(60), t(60));
        let r = m.record(Dtc::PlantStatusLost).expect("a record");
        assert_eq!(
            (
                r.occurrences,
                r.first_seen,
                r.last_seen,
                r.snapshot.map(|s| s.at)
            ),
            (2, t(10), t(60), Some(t(10))),
            "the snapshot is of the first failure"
        );
    }

    #[test]
    fn a_confirmed_code_ages_out_after_its_clean_cycles_only() {
        let mut m = DtcMemory::new(3);
        m.report(Dtc::PlantStatusLost, failed(10), t(10));
        m.report(Dtc::PlantStatusLost, Test::Passed, t(20));
        m.new_operation_cycle();
        // Failed last cycle: still pending until a clean one ends.
        assert_eq!(status(&m, Dtc::PlantStatusLost), 0x6C);
        m.report(Dtc::PlantStatusLost, Test::Passed, t(30));
        m.new_operation_cycle();
        let aging = |m: &DtcMemory| m.record(Dtc::PlantStatusLost).map(|r| r.aging);
        assert_eq!(
            (status(&m, Dtc::PlantStatusLost), aging(&m)),
            (0x68, Some(1))
        );
        // A cycle whose test never completed does not count.
        m.new_operation_cycle();
        assert_eq!(aging(&m), Some(1));
        m.report(Dtc::PlantStatusLost, Test::Passed, t(40));
        m.new_operation_cycle();
        assert_eq!(aging(&m), Some(2));
        m.report(Dtc::PlantStatusLost, Test::Passed, t(50));
        m.new_operation_cycle();
        let r = m.record(Dtc::PlantStatusLost).copied().expect("a record");
        assert_eq!(
            (r.status, r.occurrences, r.snapshot),
            (0x60, 0, None),
            "aged out"
        );
        // A failure restarts the aging.
        m.report(Dtc::GearImplausible, failed(60), t(60));
        m.new_operation_cycle();
        m.report(Dtc::GearImplausible, Test::Passed, t(70));
        m.new_operation_cycle();
        m.report(Dtc::GearImplausible, failed(80), t(80));
        assert_eq!(m.record(Dtc::GearImplausible).map(|r| r.aging), Some(0));
    }

    #[test]
    fn a_clear_makes_codes_as_new_and_a_restore_begins_a_cycle() {
        let mut m = DtcMemory::new(3);
        m.report(Dtc::PlantStatusLost, failed(10), t(10));
        m.report(Dtc::GearImplausible, failed(40), t(40));
        m.clear(Some(0xC402));
        assert_eq!(status(&m, Dtc::GearImplausible), 0x50);
        assert_eq!(m.active_code(), 0xC100);
        assert_eq!(
            m.take_ended(),
            vec![0xC402],
            "its testFailed ended by the clear"
        );
        assert_eq!(m.take_ended(), Vec::<u16>::new());
        let mut again = DtcMemory::new(3);
        again.restore(m.records().iter().copied());
        let r = again
            .record(Dtc::PlantStatusLost)
            .copied()
            .expect("a record");
        assert_eq!(
            (r.status, r.occurrences),
            (0x6C, 1),
            "not failed in the new cycle"
        );
        assert!(!again.any_active());
        m.clear(None);
        assert!(m
            .records()
            .iter()
            .all(|r| r.status == 0x50 && r.occurrences == 0));
        assert!(!m.any_active());
        assert_eq!(m.take_ended(), vec![0xC100]);
        m.report(Dtc::DriverInputsLost, failed(90), t(90));
        m.new_operation_cycle();
        assert_eq!(
            m.take_ended(),
            vec![0xC140],
            "a new cycle ends testFailed too"
        );
    }
}
