//! The server: sessions, SecurityAccess, and the services of the description.
use crate::description::{Description, Did, DidKind, SecurityLevel};
use crate::nrc::*;
use crate::Timestamp;

/// How a request was addressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Addressing {
    Physical,
    /// To every ECU (0x7DF): some NRCs are suppressed.
    Functional,
}

/// A live value the application serves for a DID.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// Physical value in the DID's unit; the description's scaling encodes it.
    Number(f64),
    /// Characters of an "ascii" DID.
    Text(Vec<u8>),
}

/// ISO 14229-1 (Annex D) DTC status bits; the application keeps the status byte
/// and drives these from its monitors.
pub mod status {
    /// The fault is present at the last test.
    pub const TEST_FAILED: u8 = 0x01;
    pub const TEST_FAILED_THIS_OPERATION_CYCLE: u8 = 0x02;
    /// Failed in this or the last operation cycle; cleared after a cycle tested clean.
    pub const PENDING: u8 = 0x04;
    /// Stored; cleared by a clear or by aging.
    pub const CONFIRMED: u8 = 0x08;
    pub const TEST_NOT_COMPLETED_SINCE_LAST_CLEAR: u8 = 0x10;
    pub const TEST_FAILED_SINCE_LAST_CLEAR: u8 = 0x20;
    pub const TEST_NOT_COMPLETED_THIS_OPERATION_CYCLE: u8 = 0x40;
    pub const WARNING_INDICATOR_REQUESTED: u8 = 0x80;
}

/// Status bits this server reports (ISO 14229-1 DTCStatusAvailabilityMask): all eight.
const STATUS_AVAILABILITY: u8 = 0xFF;
/// DTCFormatIdentifier of 0x19 01: ISO 14229-1 DTC format.
const DTC_FORMAT_ISO14229_1: u8 = 0x01;
/// The most DIDs one 0x22 request may ask for.
const MAX_DIDS_PER_READ: usize = 16;
/// ISO 14229-1 F186: the active session, served by the server itself.
const DID_ACTIVE_SESSION: u16 = 0xF186;
/// NRCs a functionally addressed request never gets (ISO 14229-1, 7.5).
const SUPPRESSED_WHEN_FUNCTIONAL: [u8; 5] = [
    SERVICE_NOT_SUPPORTED,
    SUB_FUNCTION_NOT_SUPPORTED,
    REQUEST_OUT_OF_RANGE,
    SUB_FUNCTION_NOT_SUPPORTED_IN_ACTIVE_SESSION,
    SERVICE_NOT_SUPPORTED_IN_ACTIVE_SESSION,
];
/// Services whose second byte is a sub-function with the
/// suppressPosRspMsgIndicationBit.
const WITH_SPRMIB: [u8; 7] = [0x10, 0x3E, 0x27, 0x11, 0x28, 0x85, 0x31];

/// An ECUReset the server asked for; the application performs it after the
/// positive response has gone out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reset {
    /// 01: silent for the description's `hard_silence_ms`, then a restart.
    Hard,
    /// 03: a restart at once.
    Soft,
}

/// Where a routine (0x31) is; its code is the first byte of the routineStatusRecord.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RoutineState {
    /// Not started since power-on (results: NRC 0x24).
    NotRun,
    Running,
    /// Ran to its end; the results are its own.
    Completed,
    /// Ended by a stopRoutine.
    Stopped,
    /// Ran to its end without a result (what it looked for was not found).
    Failed,
    /// Ended because a condition of its start no longer held (its pending start
    /// gets NRC 0x22).
    Aborted,
}

impl RoutineState {
    /// The status byte that opens the routineStatusRecord.
    pub fn code(self) -> u8 {
        match self {
            RoutineState::Completed => 0x00,
            RoutineState::Running => 0x01,
            RoutineState::Stopped => 0x02,
            RoutineState::Failed => 0x03,
            RoutineState::Aborted => 0x04,
            RoutineState::NotRun => 0xFF,
        }
    }
}

/// What the server needs of the ECU it serves.
pub trait Application {
    /// The live value of the DID named `did` in the description, `None` if it has none.
    fn value(&self, did: &str) -> Option<Value>;
    /// The ISO 14229-1 status byte of the DTC named `name` ([`status`] bits).
    fn dtc_status(&self, name: &str) -> u8;
    /// ClearDiagnosticInformation: every DTC (`None`) or the one named.
    fn clear_dtcs(&mut self, now: Timestamp, name: Option<&str>);
    /// WriteDataByIdentifier of the DID named `did` (the server checked session,
    /// security and length): `Err(nrc)` when the value is refused (0x31 out of
    /// range, 0x22 conditions, 0x72 the write failed).
    fn write_value(&mut self, now: Timestamp, did: &str, data: &[u8]) -> Result<(), u8>;
    /// WriteDataByIdentifier of a numeric DID: `value` in its unit, within its
    /// `write_range` (the server checked); `Err(nrc)` as for [`Application::write_value`].
    fn write_number(&mut self, _now: Timestamp, _did: &str, _value: f64) -> Result<(), u8> {
        Err(REQUEST_OUT_OF_RANGE)
    }
    /// The DTC's first-failure snapshot: the value DID `did` had then, `None` when
    /// the DTC has no snapshot (it has not failed since the last clear).
    fn dtc_snapshot(&self, name: &str, did: &str) -> Option<Value>;
    /// The DTC's extended data record named `record` in the description, `None`
    /// when the DTC has none stored.
    fn dtc_extended_data(&self, name: &str, record: &str) -> Option<u32>;
    /// InputOutputControlByIdentifier of the DID named `did` (the server checked
    /// session, security, length and range): `Some(value)` a short-term adjustment to
    /// `value` in the DID's unit, `None` control back to the ECU. `Err(nrc)` when
    /// refused (0x22 conditions). An application that controls nothing keeps this.
    fn io_control(&mut self, _now: Timestamp, _did: &str, _adjust: Option<f64>) -> Result<(), u8> {
        Err(REQUEST_OUT_OF_RANGE)
    }
    /// RoutineControl startRoutine of the routine named `routine` (the server checked
    /// session, security, length and that it is not running): `Err(nrc)` when
    /// refused (0x22 conditions). It then runs until [`Application::routine_state`]
    /// says otherwise.
    fn routine_start(&mut self, _now: Timestamp, _routine: &str) -> Result<(), u8> {
        Err(REQUEST_OUT_OF_RANGE)
    }
    /// stopRoutine of a running routine.
    fn routine_stop(&mut self, _now: Timestamp, _routine: &str) -> Result<(), u8> {
        Err(REQUEST_OUT_OF_RANGE)
    }
    fn routine_state(&self, _routine: &str) -> RoutineState {
        RoutineState::NotRun
    }
    /// A result DID `did` of the routine's last run, when the run has its own
    /// value of it (else the status record carries the DID's value now).
    fn routine_result(&self, _routine: &str, _did: &str) -> Option<Value> {
        None
    }
}

/// A startRoutine answered with NRC 0x78: its final response follows when the
/// routine ends, and another 0x78 every half P2* until then.
#[derive(Debug, Clone, Copy)]
struct Pending {
    routine: u16,
    next_pending: Timestamp,
}

#[derive(Debug, Clone, Default)]
struct Security {
    /// The unlocked level (its requestSeed sub-function).
    unlocked: Option<u8>,
    /// The last seed sent, for which level; a sendKey uses it up.
    seed: Option<(u8, u32)>,
    /// Wrong keys since the last delay or success.
    failed: u8,
    /// Until when requestSeed is refused with 0x37.
    delay_until: Option<Timestamp>,
}

/// A UDS server over one description.
pub struct Server {
    desc: Description,
    session: u8,
    last_request: Timestamp,
    security: Security,
    rng: u64,
    normal_tx: bool,
    dtc_setting: bool,
    reset: Option<Reset>,
    pending: Option<Pending>,
}

type Outcome = Result<Vec<u8>, u8>;

impl Server {
    /// `seed` seeds the SecurityAccess seeds (with each request's instant): the same
    /// seed and requests give the same seeds, as lockstep needs.
    pub fn new(desc: Description, seed: u64) -> Server {
        Server {
            desc,
            session: 0x01,
            last_request: Timestamp::ZERO,
            security: Security::default(),
            rng: seed | 1,
            normal_tx: true,
            dtc_setting: true,
            reset: None,
            pending: None,
        }
    }

    /// CommunicationControl: whether the ECU may send its normal (cyclic) messages.
    pub fn normal_tx_enabled(&self) -> bool {
        self.normal_tx
    }

    /// ControlDTCSetting: whether DTCs may change status.
    pub fn dtc_setting_on(&self) -> bool {
        self.dtc_setting
    }

    /// The reset the last request asked for, once: the caller performs it.
    pub fn take_reset(&mut self) -> Option<Reset> {
        self.reset.take()
    }

    /// The server after an ECU reset: default session, locked, TX and DTC setting
    /// on; a running SecurityAccess delay and its attempt count survive (so a reset
    /// cannot be used to skip the delay).
    pub fn restarted(&self) -> Server {
        Server {
            desc: self.desc.clone(),
            session: 0x01,
            last_request: self.last_request,
            security: Security {
                failed: self.security.failed,
                delay_until: self.security.delay_until,
                ..Security::default()
            },
            rng: self.rng,
            normal_tx: true,
            dtc_setting: true,
            reset: None,
            // A reset ends every routine, and its start is not answered.
            pending: None,
        }
    }

    pub fn description(&self) -> &Description {
        &self.desc
    }

    /// The active session's id (0x01 default, 0x03 extended).
    pub fn session(&self) -> u8 {
        self.session
    }

    /// The unlocked security level's requestSeed sub-function, if any.
    pub fn unlocked(&self) -> Option<u8> {
        self.security.unlocked
    }

    /// When [`handle_timeout`](Server::handle_timeout) is next needed: the S3
    /// fallback or the end of a SecurityAccess delay.
    pub fn poll_timeout(&self) -> Option<Timestamp> {
        let s3 = self.s3_running().then(|| self.last_request + self.desc.s3);
        let pending = self.pending.map(|p| p.next_pending);
        [s3, self.security.delay_until, pending]
            .into_iter()
            .flatten()
            .min()
    }

    /// S3 runs in a non-default session, and not while a response is pending
    /// (ISO 14229-2: it restarts when the final response has gone).
    fn s3_running(&self) -> bool {
        self.session != 0x01 && self.pending.is_none()
    }

    /// A routine's start is waiting for its final response.
    pub fn response_pending(&self) -> bool {
        self.pending.is_some()
    }

    /// The next response of a pending startRoutine, if one is due at `now`: the
    /// final one once the routine is no longer running (positive with its status
    /// record; NRC 0x22 when it was aborted), else another NRC 0x78 every half P2*.
    pub fn poll_response(&mut self, now: Timestamp, app: &impl Application) -> Option<Vec<u8>> {
        let p = self.pending?;
        let state = app.routine_state(&self.desc.routine(p.routine)?.name);
        if state == RoutineState::Running {
            if now < p.next_pending {
                return None;
            }
            self.pending = Some(Pending {
                next_pending: now + self.desc.p2_star / 2,
                ..p
            });
            return Some(vec![0x7F, 0x31, RESPONSE_PENDING]);
        }
        self.pending = None;
        self.last_request = now;
        Some(match state {
            RoutineState::Aborted => vec![0x7F, 0x31, CONDITIONS_NOT_CORRECT],
            RoutineState::NotRun => vec![0x7F, 0x31, GENERAL_REJECT],
            _ => self.routine_record(0x01, self.desc.routine(p.routine)?, state, app),
        })
    }

    pub fn handle_timeout(&mut self, now: Timestamp) {
        if self.s3_running() && now >= self.last_request + self.desc.s3 {
            self.enter_session(0x01);
        }
        if self.security.delay_until.is_some_and(|t| now >= t) {
            self.security.delay_until = None;
            self.security.failed = 0;
        }
    }

    /// A request arrived at `now`; returns the response to send, if any.
    pub fn handle_request(
        &mut self,
        now: Timestamp,
        req: &[u8],
        addressing: Addressing,
        app: &mut impl Application,
    ) -> Option<Vec<u8>> {
        self.handle_timeout(now);
        if let Some(answer) = crate::obd::answer(&self.desc, req, addressing, &*app) {
            return answer;
        }
        let sid = *req.first()?;
        let outcome = self.dispatch(now, req, app);
        // S3 restarts with every request, whatever its outcome.
        self.last_request = now;
        // Nothing longer than ISO-TP carries (4095 bytes) leaves unanswered.
        let outcome = outcome.and_then(|r| {
            if r.len() > 4095 {
                Err(RESPONSE_TOO_LONG)
            } else {
                Ok(r)
            }
        });
        match outcome {
            Ok(resp) => {
                let suppress =
                    WITH_SPRMIB.contains(&sid) && req.get(1).is_some_and(|b| b & 0x80 != 0);
                (!suppress).then_some(resp)
            }
            Err(code) => {
                let quiet = addressing == Addressing::Functional
                    && SUPPRESSED_WHEN_FUNCTIONAL.contains(&code);
                (!quiet).then(|| vec![0x7F, sid, code])
            }
        }
    }

    fn session_name(&self) -> &str {
        self.desc
            .session(self.session)
            .map(|s| s.name.as_str())
            .unwrap_or("default")
    }

    fn dispatch(&mut self, now: Timestamp, req: &[u8], app: &mut impl Application) -> Outcome {
        let sid = req[0];
        let service = self.desc.service(sid).ok_or(SERVICE_NOT_SUPPORTED)?;
        let active = self.session_name();
        if !service.sessions.iter().any(|s| s == active) {
            return Err(SERVICE_NOT_SUPPORTED_IN_ACTIVE_SESSION);
        }
        match sid {
            0x10 => self.session_control(req),
            0x3E => tester_present(req),
            0x22 => self.read_data(req, app),
            0x27 => self.security_access(now, req),
            0x19 => self.read_dtc_information(req, app),
            0x14 => self.clear_diagnostic_information(now, req, app),
            0x11 => self.ecu_reset(req),
            0x2E => self.write_data(now, req, app),
            0x28 => self.communication_control(req),
            0x85 => self.control_dtc_setting(req),
            0x2F => self.io_control(now, req, app),
            0x31 => self.routine_control(now, req, app),
            // Listed in the description but not built: a test keeps this unreachable.
            _ => Err(SERVICE_NOT_SUPPORTED),
        }
    }

    fn enter_session(&mut self, id: u8) {
        if id == 0x01 {
            // What the non-default sessions allowed ends with them (ISO 14229-1, 9.5, 9.9).
            self.normal_tx = true;
            self.dtc_setting = true;
        }
        self.session = id;
        // Every session change locks the server again (ISO 14229-1, 9.4).
        self.security.unlocked = None;
        self.security.seed = None;
    }

    fn session_control(&mut self, req: &[u8]) -> Outcome {
        let sf = *req.get(1).ok_or(INCORRECT_MESSAGE_LENGTH)? & 0x7F;
        let session = self.desc.session(sf).ok_or(SUB_FUNCTION_NOT_SUPPORTED)?;
        if req.len() != 2 {
            return Err(INCORRECT_MESSAGE_LENGTH);
        }
        if session.refused.is_some() {
            return Err(CONDITIONS_NOT_CORRECT);
        }
        self.enter_session(sf);
        let p2 = u16::try_from(self.desc.p2.as_millis()).unwrap_or(u16::MAX);
        let p2_star = u16::try_from(self.desc.p2_star.as_millis() / 10).unwrap_or(u16::MAX);
        let [a, b] = p2.to_be_bytes();
        let [c, d] = p2_star.to_be_bytes();
        Ok(vec![0x50, sf, a, b, c, d])
    }

    /// The DID a write or control request (SID, DID, ...) names, when the active
    /// session is one of its `sessions` and its `security` level is unlocked: else
    /// 0x13 (under 4 bytes), 0x31, 0x33, in that order.
    fn did_of(
        &self,
        req: &[u8],
        sessions: fn(&Did) -> &[String],
        security: fn(&Did) -> Option<u8>,
    ) -> Result<&Did, u8> {
        if req.len() < 4 {
            return Err(INCORRECT_MESSAGE_LENGTH);
        }
        let id = u16::from_be_bytes([req[1], req[2]]);
        let did = self
            .desc
            .did(id)
            .filter(|d| self.in_session(sessions(d)))
            .ok_or(REQUEST_OUT_OF_RANGE)?;
        if !self.unlocked_for(security(did)) {
            return Err(SECURITY_ACCESS_DENIED);
        }
        Ok(did)
    }

    /// The active session is one of `sessions`.
    fn in_session(&self, sessions: &[String]) -> bool {
        let active = self.session_name();
        sessions.iter().any(|s| s == active)
    }

    /// `level` (if any) is the unlocked security level.
    fn unlocked_for(&self, level: Option<u8>) -> bool {
        level.is_none_or(|l| self.security.unlocked == Some(l))
    }

    /// 0x2F may control `did` now: its session and security level are the server's
    /// (the checks of a request, for a control that lasts beyond it).
    pub fn may_control(&self, did: &Did) -> bool {
        self.in_session(&did.io_control) && self.unlocked_for(did.io_security)
    }

    /// A running routine may go on: its session and security level are the server's.
    pub fn may_run(&self, routine: &crate::Routine) -> bool {
        self.in_session(&routine.sessions) && self.unlocked_for(routine.security)
    }

    fn write_data(&self, now: Timestamp, req: &[u8], app: &mut impl Application) -> Outcome {
        let did = self.did_of(req, |d| &d.write, |d| d.write_security)?;
        if req.len() - 3 != usize::from(did.bytes) {
            return Err(INCORRECT_MESSAGE_LENGTH);
        }
        match did.decode_number(&req[3..]) {
            Some(v) => {
                // A numeric DID is written as a value within its write_range.
                let [lo, hi] = did.write_range.ok_or(REQUEST_OUT_OF_RANGE)?;
                if !(lo..=hi).contains(&v) {
                    return Err(REQUEST_OUT_OF_RANGE);
                }
                app.write_number(now, &did.name, v)?;
            }
            None => app.write_value(now, &did.name, &req[3..])?,
        }
        Ok(vec![0x6E, req[1], req[2]])
    }

    fn ecu_reset(&mut self, req: &[u8]) -> Outcome {
        let sf = *req.get(1).ok_or(INCORRECT_MESSAGE_LENGTH)? & 0x7F;
        let kind = match sf {
            0x01 => Reset::Hard,
            0x03 => Reset::Soft,
            _ => return Err(SUB_FUNCTION_NOT_SUPPORTED),
        };
        if req.len() != 2 {
            return Err(INCORRECT_MESSAGE_LENGTH);
        }
        self.reset = Some(kind);
        // powerDownTime is only sent for 04 (enableRapidPowerShutDown).
        Ok(vec![0x51, sf])
    }

    fn communication_control(&mut self, req: &[u8]) -> Outcome {
        let sf = *req.get(1).ok_or(INCORRECT_MESSAGE_LENGTH)? & 0x7F;
        let tx = match sf {
            0x00 => true,
            0x01 => false,
            _ => return Err(SUB_FUNCTION_NOT_SUPPORTED),
        };
        if req.len() != 3 {
            return Err(INCORRECT_MESSAGE_LENGTH);
        }
        // communicationType: bits 0-1 normal (01), NM (02), both (03); bits 4-7 the
        // subnet: 0 all networks, F the one the request came on (ISO 14229-1 B.1),
        // both this TCU's one bus; 1..E name networks it does not have.
        if !matches!(req[2] & 0x0F, 0x01 | 0x03) || !matches!(req[2] >> 4, 0x0 | 0xF) {
            return Err(REQUEST_OUT_OF_RANGE);
        }
        self.normal_tx = tx;
        Ok(vec![0x68, sf])
    }

    fn control_dtc_setting(&mut self, req: &[u8]) -> Outcome {
        let sf = *req.get(1).ok_or(INCORRECT_MESSAGE_LENGTH)? & 0x7F;
        let on = match sf {
            0x01 => true,
            0x02 => false,
            _ => return Err(SUB_FUNCTION_NOT_SUPPORTED),
        };
        // No DTCSettingControlOptionRecord, or the group of all DTCs.
        match &req[2..] {
            [] | [0xFF, 0xFF, 0xFF] => {}
            [_, _, _] => return Err(REQUEST_OUT_OF_RANGE),
            _ => return Err(INCORRECT_MESSAGE_LENGTH),
        }
        self.dtc_setting = on;
        Ok(vec![0xC5, sf])
    }

    /// 0x2F: returnControlToECU (00) or shortTermAdjustment (03) of a DID the
    /// description lets this session control; the answer echoes the DID and the
    /// option and gives the DID's value now.
    fn io_control(&self, now: Timestamp, req: &[u8], app: &mut impl Application) -> Outcome {
        let did = self.did_of(req, |d| &d.io_control, |d| d.io_security)?;
        let adjust = match req[3] {
            0x00 if req.len() == 4 => None,
            0x03 if req.len() == 4 + usize::from(did.bytes) => {
                let v = did
                    .decode_number(&req[4..])
                    .ok_or(INCORRECT_MESSAGE_LENGTH)?;
                let [lo, hi] = did.io_range.ok_or(REQUEST_OUT_OF_RANGE)?;
                // Within a raw step of the range's ends: they may not be on the grid.
                if v < lo - did.scale / 2.0 || v > hi + did.scale / 2.0 {
                    return Err(REQUEST_OUT_OF_RANGE);
                }
                Some(v.clamp(lo, hi))
            }
            0x00 | 0x03 => return Err(INCORRECT_MESSAGE_LENGTH),
            // resetToDefault and freezeCurrentState: not offered.
            _ => return Err(REQUEST_OUT_OF_RANGE),
        };
        app.io_control(now, &did.name, adjust)?;
        let mut resp = vec![0x6F, req[1], req[2], req[3]];
        match app.value(&did.name) {
            Some(Value::Number(x)) => resp.extend(did.encode_number(x)),
            _ => return Err(CONDITIONS_NOT_CORRECT),
        }
        Ok(resp)
    }

    /// 0x31: startRoutine (01) answers NRC 0x78 and its final response when the
    /// routine ends (see [`Server::poll_response`]); stopRoutine (02) and
    /// requestRoutineResults (03) answer at once with the status record.
    fn routine_control(
        &mut self,
        now: Timestamp,
        req: &[u8],
        app: &mut impl Application,
    ) -> Outcome {
        let sf = *req.get(1).ok_or(INCORRECT_MESSAGE_LENGTH)? & 0x7F;
        if !matches!(sf, 0x01..=0x03) {
            return Err(SUB_FUNCTION_NOT_SUPPORTED);
        }
        if req.len() < 4 {
            return Err(INCORRECT_MESSAGE_LENGTH);
        }
        let id = u16::from_be_bytes([req[2], req[3]]);
        let routine = self
            .desc
            .routine(id)
            .filter(|r| self.in_session(&r.sessions))
            .cloned()
            .ok_or(REQUEST_OUT_OF_RANGE)?;
        if !self.unlocked_for(routine.security) {
            return Err(SECURITY_ACCESS_DENIED);
        }
        // These routines take no routineControlOptionRecord.
        if req.len() != 4 {
            return Err(INCORRECT_MESSAGE_LENGTH);
        }
        let state = app.routine_state(&routine.name);
        match sf {
            0x01 => {
                if state == RoutineState::Running {
                    return Err(REQUEST_SEQUENCE_ERROR);
                }
                app.routine_start(now, &routine.name)?;
                self.pending = Some(Pending {
                    routine: id,
                    next_pending: now + self.desc.p2_star / 2,
                });
                Err(RESPONSE_PENDING)
            }
            0x02 => {
                if state != RoutineState::Running {
                    return Err(REQUEST_SEQUENCE_ERROR);
                }
                app.routine_stop(now, &routine.name)?;
                let state = app.routine_state(&routine.name);
                Ok(self.routine_record(sf, &routine, state, app))
            }
            _ => {
                if state == RoutineState::NotRun {
                    return Err(REQUEST_SEQUENCE_ERROR);
                }
                Ok(self.routine_record(sf, &routine, state, app))
            }
        }
    }

    /// 71 sf RID, the state's code, then each result DID's value: the run's own, or
    /// the DID's now.
    fn routine_record(
        &self,
        sf: u8,
        routine: &crate::Routine,
        state: RoutineState,
        app: &impl Application,
    ) -> Vec<u8> {
        let mut resp = vec![0x71, sf];
        resp.extend_from_slice(&routine.id.to_be_bytes());
        resp.push(state.code());
        for name in &routine.results {
            if let Some(did) = self.desc.did_named(name) {
                let value = app
                    .routine_result(&routine.name, name)
                    .or_else(|| app.value(name));
                let x = match value {
                    Some(Value::Number(x)) => x,
                    _ => f64::NAN,
                };
                resp.extend(did.encode_number(x));
            }
        }
        resp
    }

    fn read_data(&self, req: &[u8], app: &impl Application) -> Outcome {
        if req.len() < 3 || req.len().is_multiple_of(2) || (req.len() - 1) / 2 > MAX_DIDS_PER_READ {
            return Err(INCORRECT_MESSAGE_LENGTH);
        }
        let active = self.session_name();
        let mut resp = vec![0x62];
        let mut served = 0;
        for pair in req[1..].chunks_exact(2) {
            let id = u16::from_be_bytes([pair[0], pair[1]]);
            // A DID not readable in this session is left out; none at all is 0x31.
            let Some(did) = self
                .desc
                .did(id)
                .filter(|d| d.read.iter().any(|s| s == active))
            else {
                continue;
            };
            let data = if id == DID_ACTIVE_SESSION {
                did.encode_number(f64::from(self.session))
            } else {
                match (did.kind, app.value(&did.name)) {
                    (DidKind::Ascii, Some(Value::Text(t))) => did.encode_ascii(&t),
                    (DidKind::Uint | DidKind::Sint, Some(Value::Number(x))) => did.encode_number(x),
                    _ => return Err(CONDITIONS_NOT_CORRECT),
                }
            };
            resp.extend_from_slice(&pair[..2]);
            resp.extend_from_slice(&data);
            served += 1;
        }
        if served == 0 {
            return Err(REQUEST_OUT_OF_RANGE);
        }
        if resp.len() > 4095 {
            return Err(RESPONSE_TOO_LONG);
        }
        Ok(resp)
    }

    fn security_access(&mut self, now: Timestamp, req: &[u8]) -> Outcome {
        let sf = *req.get(1).ok_or(INCORRECT_MESSAGE_LENGTH)? & 0x7F;
        let request_seed = sf % 2 == 1;
        let level_id = if request_seed { sf } else { sf.wrapping_sub(1) };
        let level = self
            .desc
            .security_level(level_id)
            .cloned()
            .ok_or(SUB_FUNCTION_NOT_SUPPORTED)?;
        if request_seed {
            self.request_seed(now, req, &level)
        } else {
            self.send_key(now, req, &level)
        }
    }

    fn request_seed(&mut self, now: Timestamp, req: &[u8], level: &SecurityLevel) -> Outcome {
        if req.len() != 2 {
            return Err(INCORRECT_MESSAGE_LENGTH);
        }
        if self.security.delay_until.is_some_and(|t| now < t) {
            return Err(REQUIRED_TIME_DELAY_NOT_EXPIRED);
        }
        let width = usize::from(level.seed_bytes);
        let mut resp = vec![0x67, req[1] & 0x7F];
        if self.security.unlocked == Some(level.id) {
            // Already unlocked: a zero seed (ISO 14229-1, 9.4.1).
            resp.resize(2 + width, 0);
            return Ok(resp);
        }
        let seed = self.next_seed(now, width);
        self.security.seed = Some((level.id, seed));
        resp.extend_from_slice(&seed.to_be_bytes()[4 - width..]);
        Ok(resp)
    }

    fn send_key(&mut self, now: Timestamp, req: &[u8], level: &SecurityLevel) -> Outcome {
        // The seed is used up by any sendKey, so a key cannot be guessed on one seed.
        let seed = self.security.seed.take();
        if req.len() != 2 + usize::from(level.seed_bytes) {
            return Err(INCORRECT_MESSAGE_LENGTH);
        }
        let Some((_, seed)) = seed.filter(|(l, _)| *l == level.id) else {
            return Err(REQUEST_SEQUENCE_ERROR);
        };
        let mut key = [0u8; 4];
        key[4 - usize::from(level.seed_bytes)..].copy_from_slice(&req[2..]);
        if u32::from_be_bytes(key) == level.key(seed) {
            self.security.unlocked = Some(level.id);
            self.security.failed = 0;
            return Ok(vec![0x67, req[1] & 0x7F]);
        }
        self.security.failed = self.security.failed.saturating_add(1);
        if self.security.failed >= level.max_attempts {
            self.security.delay_until = Some(now + level.delay());
            return Err(EXCEEDED_NUMBER_OF_ATTEMPTS);
        }
        Err(INVALID_KEY)
    }

    /// A nonzero seed of `width` bytes: xorshift64* stirred with the request's instant.
    fn next_seed(&mut self, now: Timestamp, width: usize) -> u32 {
        let mask = if width >= 4 {
            u32::MAX
        } else {
            (1u32 << (8 * width)) - 1
        };
        self.rng ^= (now.as_micros() as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        loop {
            self.rng ^= self.rng >> 12;
            self.rng ^= self.rng << 25;
            self.rng ^= self.rng >> 27;
            let x = (self.rng.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 32) as u32 & mask;
            if x != 0 {
                return x;
            }
            self.rng |= 1;
        }
    }

    fn read_dtc_information(&self, req: &[u8], app: &impl Application) -> Outcome {
        let sf = *req.get(1).ok_or(INCORRECT_MESSAGE_LENGTH)?;
        let mut dtcs: Vec<(u32, u8)> = self
            .desc
            .dtcs
            .iter()
            .map(|d| (d.number, app.dtc_status(&d.name)))
            .collect();
        dtcs.sort_unstable();
        let records = |list: &[(u32, u8)], resp: &mut Vec<u8>| {
            for (n, s) in list {
                resp.extend_from_slice(&n.to_be_bytes()[1..]);
                resp.push(*s);
            }
        };
        match sf {
            0x01 | 0x02 => {
                if req.len() != 3 {
                    return Err(INCORRECT_MESSAGE_LENGTH);
                }
                let mask = req[2] & STATUS_AVAILABILITY;
                let hit: Vec<(u32, u8)> = dtcs.into_iter().filter(|(_, s)| s & mask != 0).collect();
                let mut resp = vec![0x59, sf, STATUS_AVAILABILITY];
                if sf == 0x01 {
                    resp.push(DTC_FORMAT_ISO14229_1);
                    let n = u16::try_from(hit.len()).unwrap_or(u16::MAX);
                    resp.extend_from_slice(&n.to_be_bytes());
                } else {
                    records(&hit, &mut resp);
                }
                Ok(resp)
            }
            0x04 => self.dtc_snapshot_record(req, app),
            0x06 => self.dtc_extended_data_record(req, app),
            0x0A => {
                if req.len() != 2 {
                    return Err(INCORRECT_MESSAGE_LENGTH);
                }
                let mut resp = vec![0x59, sf, STATUS_AVAILABILITY];
                records(&dtcs, &mut resp);
                Ok(resp)
            }
            _ => Err(SUB_FUNCTION_NOT_SUPPORTED),
        }
    }

    /// The described DTC a 0x19 04/06 request names (bytes 2..5), or 0x31.
    fn dtc_of(&self, req: &[u8]) -> Result<&crate::Dtc, u8> {
        if req.len() != 6 {
            return Err(INCORRECT_MESSAGE_LENGTH);
        }
        let number = u32::from_be_bytes([0, req[2], req[3], req[4]]);
        self.desc
            .dtcs
            .iter()
            .find(|d| d.number == number)
            .ok_or(REQUEST_OUT_OF_RANGE)
    }

    fn dtc_snapshot_record(&self, req: &[u8], app: &impl Application) -> Outcome {
        let dtc = self.dtc_of(req)?;
        let snap = &self.desc.snapshot;
        if req[5] != snap.record && req[5] != 0xFF {
            return Err(REQUEST_OUT_OF_RANGE);
        }
        let mut resp = vec![
            0x59,
            0x04,
            req[2],
            req[3],
            req[4],
            app.dtc_status(&dtc.name),
        ];
        let mut record = vec![snap.record, 0];
        for name in &snap.dids {
            let Some(did) = self.desc.did_named(name) else {
                continue;
            };
            let data = match (did.kind, app.dtc_snapshot(&dtc.name, name)) {
                (DidKind::Ascii, Some(Value::Text(t))) => did.encode_ascii(&t),
                (DidKind::Uint | DidKind::Sint, Some(Value::Number(x))) => did.encode_number(x),
                // No snapshot stored: the response carries the DTC and its status only.
                _ => return Ok(resp),
            };
            record.extend_from_slice(&did.id.to_be_bytes());
            record.extend_from_slice(&data);
            record[1] += 1;
        }
        resp.extend_from_slice(&record);
        Ok(resp)
    }

    fn dtc_extended_data_record(&self, req: &[u8], app: &impl Application) -> Outcome {
        let dtc = self.dtc_of(req)?;
        let wanted: Vec<_> = self
            .desc
            .extended_data
            .iter()
            .filter(|e| req[5] == 0xFF || req[5] == e.record)
            .collect();
        if wanted.is_empty() {
            return Err(REQUEST_OUT_OF_RANGE);
        }
        let mut resp = vec![
            0x59,
            0x06,
            req[2],
            req[3],
            req[4],
            app.dtc_status(&dtc.name),
        ];
        for e in wanted {
            if let Some(v) = app.dtc_extended_data(&dtc.name, &e.name) {
                let max = if e.bytes >= 4 {
                    u32::MAX
                } else {
                    (1 << (8 * e.bytes)) - 1
                };
                resp.push(e.record);
                resp.extend_from_slice(&v.min(max).to_be_bytes()[4 - usize::from(e.bytes)..]);
            }
        }
        Ok(resp)
    }

    fn clear_diagnostic_information(
        &self,
        now: Timestamp,
        req: &[u8],
        app: &mut impl Application,
    ) -> Outcome {
        // groupOfDTC, and the MemorySelection of ISO 14229-1:2020 if given.
        match req.len() {
            4 => {}
            5 if req[4] == self.desc.memory_selection => {}
            5 => return Err(REQUEST_OUT_OF_RANGE),
            _ => return Err(INCORRECT_MESSAGE_LENGTH),
        }
        let group = u32::from_be_bytes([0, req[1], req[2], req[3]]);
        if group == 0xFF_FFFF {
            app.clear_dtcs(now, None);
        } else {
            let dtc = self.desc.dtcs.iter().find(|d| d.number == group);
            let dtc = dtc.ok_or(REQUEST_OUT_OF_RANGE)?;
            app.clear_dtcs(now, Some(&dtc.name));
        }
        Ok(vec![0x54])
    }
}

fn tester_present(req: &[u8]) -> Outcome {
    let sf = *req.get(1).ok_or(INCORRECT_MESSAGE_LENGTH)? & 0x7F;
    if sf != 0x00 {
        return Err(SUB_FUNCTION_NOT_SUPPORTED);
    }
    if req.len() != 2 {
        return Err(INCORRECT_MESSAGE_LENGTH);
    }
    Ok(vec![0x7E, 0x00])
}
