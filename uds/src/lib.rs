//! A sans-IO UDS server (ISO 14229-1), serving what `diagnostics.toml` describes.
//!
//! # Why sans-IO
//!
//! Like the node cores (`dct-core`) and the ISO-TP transport (crate `isotp`), the
//! server is a state machine and nothing else: a request's bytes and the time come in
//! as arguments, the response's bytes come out. Sessions, the S3 timer and the
//! SecurityAccess delay run on the `now` it is given, and its seeds come from a
//! generator seeded by the caller. So the same server answers a tester on a
//! SocketCAN interface in real time, in `dct-sim` and in lockstep runs, with the
//! same bytes given the same requests at the same instants.
//!
//! # The description is the source of truth
//!
//! [`Description::tcu`] is `diagnostics.toml`, embedded at build time: sessions,
//! services per session, SecurityAccess levels and their key algorithm, DIDs with
//! their encoding, and DTCs. The server answers exactly what it lists; the Python
//! tests and tools read the same file. The application (the TCU) supplies the live
//! values by DID name and its fault memory through [`Application`].
//!
//! # NRC order
//!
//! A request is checked in the order of ISO 14229-1's general server response
//! behaviour: SID supported (0x11), SID supported in the active session (0x7F),
//! minimum length (0x13), sub-function supported (0x12), then each service's own
//! checks (length 0x13, request out of range 0x31, sequence 0x24, conditions 0x22,
//! security 0x33 and its attempt counter 0x35/0x36/0x37). Functionally addressed
//! requests get no NRC 0x11, 0x12, 0x31, 0x7E or 0x7F, as the standard says; the
//! suppressPosRspMsgIndicationBit suppresses positive responses only.
#![forbid(unsafe_code)]

mod description;
mod obd;
mod server;

pub use description::{
    Description, DescriptionError, Did, DidKind, Dtc, ExtendedDataRecord, ObdKind, ObdPid, Routine,
    SecurityLevel, Session, SnapshotRecord, OBD_SERVICES,
};
pub use server::{status, Addressing, Application, Reset, RoutineState, Server, Value};

/// Time since the start of a run, as the workspace's cores take it.
pub type Timestamp = std::time::Duration;

/// Negative response codes this server sends (ISO 14229-1 Annex A).
pub mod nrc {
    pub const GENERAL_REJECT: u8 = 0x10;
    pub const SERVICE_NOT_SUPPORTED: u8 = 0x11;
    pub const SUB_FUNCTION_NOT_SUPPORTED: u8 = 0x12;
    pub const INCORRECT_MESSAGE_LENGTH: u8 = 0x13;
    pub const RESPONSE_TOO_LONG: u8 = 0x14;
    pub const CONDITIONS_NOT_CORRECT: u8 = 0x22;
    pub const REQUEST_SEQUENCE_ERROR: u8 = 0x24;
    pub const REQUEST_OUT_OF_RANGE: u8 = 0x31;
    /// requestCorrectlyReceived-ResponsePending: the final response follows.
    pub const RESPONSE_PENDING: u8 = 0x78;
    pub const SECURITY_ACCESS_DENIED: u8 = 0x33;
    pub const INVALID_KEY: u8 = 0x35;
    pub const EXCEEDED_NUMBER_OF_ATTEMPTS: u8 = 0x36;
    pub const REQUIRED_TIME_DELAY_NOT_EXPIRED: u8 = 0x37;
    pub const SUB_FUNCTION_NOT_SUPPORTED_IN_ACTIVE_SESSION: u8 = 0x7E;
    pub const SERVICE_NOT_SUPPORTED_IN_ACTIVE_SESSION: u8 = 0x7F;
}
