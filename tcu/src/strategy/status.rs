//! The DBC-coded status values: shift phase and refusal reason.

/// Shift phase (DBC `TCU_ShiftPhase`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Phase {
    #[default]
    Idle,
    Fill,
    Torque,
    Inertia,
    End,
}

impl Phase {
    pub fn raw(self) -> u8 {
        match self {
            Phase::Idle => 0,
            Phase::Fill => 1,
            Phase::Torque => 2,
            Phase::Inertia => 3,
            Phase::End => 4,
        }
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

impl Refusal {
    pub fn raw(self) -> u8 {
        match self {
            Refusal::None => 0,
            Refusal::OverRev => 1,
            Refusal::Lug => 2,
            Refusal::NotInManual => 3,
            Refusal::ShiftInProgress => 4,
            Refusal::NoGear => 5,
        }
    }
}
