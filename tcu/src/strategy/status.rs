//! The status values the strategy reports in `TCU_Status`: shift phase and refusal
//! reason, coded by the DBC's value tables (the enums dbc-codegen generates), so the
//! numbers are written in the DBC only.
use dct_dbc::{TcuStatusTcuShiftPhase, TcuStatusTcuShiftRefused};

/// Shift phase (DBC `TCU_ShiftPhase`). The strategy's own type, without the generated
/// enum's `_Other(u8)`: the strategy never reports a value outside the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Phase {
    #[default]
    Idle,
    Fill,
    Torque,
    Inertia,
    End,
}

impl From<Phase> for TcuStatusTcuShiftPhase {
    fn from(p: Phase) -> Self {
        match p {
            Phase::Idle => TcuStatusTcuShiftPhase::Idle,
            Phase::Fill => TcuStatusTcuShiftPhase::Fill,
            Phase::Torque => TcuStatusTcuShiftPhase::Torque,
            Phase::Inertia => TcuStatusTcuShiftPhase::Inertia,
            Phase::End => TcuStatusTcuShiftPhase::End,
        }
    }
}

impl Phase {
    /// The raw `TCU_ShiftPhase` value.
    pub fn raw(self) -> u8 {
        TcuStatusTcuShiftPhase::from(self).into()
    }
}

/// Why a manual request was refused (DBC `TCU_ShiftRefused`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Refusal {
    #[default]
    None,
    /// The engine would exceed its highest speed after the downshift.
    OverRev,
    /// The engine would drop below its lowest pulling speed after the upshift.
    Lug,
    /// Requests are honoured in M only.
    NotInManual,
    /// A shift is running; one request at a time.
    ShiftInProgress,
    /// No gear above 6th or below 1st (or none engaged).
    NoGear,
}

impl From<Refusal> for TcuStatusTcuShiftRefused {
    fn from(r: Refusal) -> Self {
        match r {
            Refusal::None => TcuStatusTcuShiftRefused::None,
            Refusal::OverRev => TcuStatusTcuShiftRefused::OverRev,
            Refusal::Lug => TcuStatusTcuShiftRefused::Lug,
            Refusal::NotInManual => TcuStatusTcuShiftRefused::NotInManual,
            Refusal::ShiftInProgress => TcuStatusTcuShiftRefused::ShiftInProgress,
            Refusal::NoGear => TcuStatusTcuShiftRefused::NoGear,
        }
    }
}

impl Refusal {
    /// The raw `TCU_ShiftRefused` value.
    pub fn raw(self) -> u8 {
        TcuStatusTcuShiftRefused::from(self).into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phases_carry_the_dbc_values() {
        let raw: Vec<u8> = [
            Phase::Idle,
            Phase::Fill,
            Phase::Torque,
            Phase::Inertia,
            Phase::End,
        ]
        .map(Phase::raw)
        .to_vec();
        assert_eq!(raw, [0, 1, 2, 3, 4]);
        assert_eq!(Phase::default().raw(), 0);
    }

    #[test]
    fn refusals_carry_the_dbc_values() {
        let raw: Vec<u8> = [
            Refusal::None,
            Refusal::OverRev,
            Refusal::Lug,
            Refusal::NotInManual,
            Refusal::ShiftInProgress,
            Refusal::NoGear,
        ]
        .map(Refusal::raw)
        .to_vec();
        assert_eq!(raw, [0, 1, 2, 3, 4, 5]);
    }

    #[test]
    fn the_raw_values_fit_the_tcu_status_frame() {
        // The generated setters check the DBC's range, so every value must pass.
        let mut st = dct_dbc::TcuStatus::try_from([0u8; 8].as_slice()).unwrap();
        st.set_tcu_shift_phase(Phase::End.into()).unwrap();
        st.set_tcu_shift_refused(Refusal::NoGear.into()).unwrap();
        assert_eq!(u8::from(st.tcu_shift_phase()), 4);
        assert_eq!(u8::from(st.tcu_shift_refused()), 5);
    }
}
