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
    /// The receiver's parameters, from the DBC's `E2E_*` attributes.
    const CHECK: P01Config;
    const SM: SmConfig;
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

/// Parameters of `E2E_P01Check` (DBC attributes of the same names with `E2E_` before).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct P01Config {
    /// Counter gap accepted right after an accepted frame; widened by 1 per check.
    pub max_delta_counter_init: u8,
    /// Repeated (or missing) frames in a row after which the next in-sequence frame
    /// starts a resynchronisation of `sync_counter_init` frames.
    pub max_no_new_or_repeated_data: u8,
    /// In-sequence frames reported `Sync` after a jump or too many repeats; 0 keeps the
    /// last valid counter after a jump, so a forged jump does not move the sequence.
    pub sync_counter_init: u8,
}

/// `E2E_P01CheckStatusType`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum P01Status {
    /// Correct CRC, counter one ahead of the last valid one.
    Ok,
    /// Correct CRC, counter ahead by 2..=MaxDeltaCounter: frames were lost.
    OkSomeLost,
    /// Correct CRC, same counter as the last valid frame.
    Repeated,
    /// Correct CRC, counter ahead by more than MaxDeltaCounter.
    WrongSequence,
    WrongCrc,
    /// The check ran without a new frame.
    NoNewData,
    /// The first correct frame after start or a reset: nothing to compare with yet.
    Initial,
    /// In sequence, but still resynchronising (only with `sync_counter_init > 0`).
    Sync,
}

/// `E2E_E_INPUTERR_WRONG`: counter 15, which profile 1 never sends; the check state is
/// left alone.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InputError;

/// What `E2E_P01Check` returned: a status, or the input error.
pub type P01Result = Result<P01Status, InputError>;

/// The `E2E_P01Check` state of one message.
#[derive(Debug, Clone, Copy)]
pub struct P01Check {
    cfg: P01Config,
    last_valid_counter: u8,
    max_delta_counter: u8,
    wait_for_first_data: bool,
    /// Frames lost before the last `OkSomeLost` (kept for diagnosis, as in the spec).
    lost_data: u8,
    no_new_or_repeated_data: u8,
    sync_counter: u8,
}

impl P01Check {
    /// `E2E_P01CheckInit`.
    pub fn new(cfg: P01Config) -> Self {
        P01Check {
            cfg,
            last_valid_counter: 0,
            max_delta_counter: 0,
            wait_for_first_data: true,
            lost_data: 0,
            no_new_or_repeated_data: 0,
            sync_counter: 0,
        }
    }

    pub fn lost_data(&self) -> u8 {
        self.lost_data
    }

    /// `E2E_P01Check` of a received frame (`Some`) or of a cycle without one (`None`).
    pub fn check<M: Protected>(&mut self, msg: Option<&M>) -> P01Result {
        let Some(msg) = msg else {
            self.widen();
            self.no_new_or_repeated_data = (self.no_new_or_repeated_data + 1).min(COUNTER_MAX);
            return Ok(P01Status::NoNewData);
        };
        let received = msg.counter();
        if received > COUNTER_MAX {
            return Err(InputError);
        }
        self.widen();
        if !verify(msg) {
            return Ok(P01Status::WrongCrc);
        }
        if self.wait_for_first_data {
            self.wait_for_first_data = false;
            self.max_delta_counter = self.cfg.max_delta_counter_init;
            self.last_valid_counter = received;
            return Ok(P01Status::Initial);
        }
        let delta = (received + COUNTER_MAX + 1 - self.last_valid_counter) % (COUNTER_MAX + 1);
        Ok(match delta {
            0 => {
                self.no_new_or_repeated_data = (self.no_new_or_repeated_data + 1).min(COUNTER_MAX);
                P01Status::Repeated
            }
            d if d <= self.max_delta_counter => {
                self.max_delta_counter = self.cfg.max_delta_counter_init;
                self.last_valid_counter = received;
                self.lost_data = d - 1;
                let fine = if d == 1 {
                    P01Status::Ok
                } else {
                    P01Status::OkSomeLost
                };
                self.in_sequence(fine)
            }
            _ => {
                self.no_new_or_repeated_data = 0;
                self.sync_counter = self.cfg.sync_counter_init;
                if self.sync_counter > 0 {
                    self.max_delta_counter = self.cfg.max_delta_counter_init;
                    self.last_valid_counter = received;
                }
                P01Status::WrongSequence
            }
        })
    }

    /// Every check widens the accepted gap by one (up to 14): each check without an
    /// accepted frame may stand for a lost one.
    fn widen(&mut self) {
        self.max_delta_counter = (self.max_delta_counter + 1).min(COUNTER_MAX);
    }

    /// Status of an in-sequence frame: `fine`, or `Sync` while resynchronising.
    fn in_sequence(&mut self, fine: P01Status) -> P01Status {
        if self.no_new_or_repeated_data > self.cfg.max_no_new_or_repeated_data {
            self.sync_counter = self.cfg.sync_counter_init;
        }
        self.no_new_or_repeated_data = 0;
        if self.sync_counter > 0 {
            self.sync_counter -= 1;
            P01Status::Sync
        } else {
            fine
        }
    }
}

/// `E2E_PCheckStatusType`: a profile's status as the state machine sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProfileStatus {
    Ok,
    Repeated,
    WrongSequence,
    Error,
    NotAvailable,
    NoNewData,
}

/// `E2E_P01MapStatusToSM` with the R4.2 profile behaviour: `Initial` is not `Ok` (the
/// first frame proves nothing about the sequence), `Sync` is.
pub fn map_status(r: P01Result) -> ProfileStatus {
    match r {
        Err(InputError) | Ok(P01Status::WrongCrc) => ProfileStatus::Error,
        Ok(P01Status::Ok | P01Status::OkSomeLost | P01Status::Sync) => ProfileStatus::Ok,
        Ok(P01Status::Repeated) => ProfileStatus::Repeated,
        Ok(P01Status::NoNewData) => ProfileStatus::NoNewData,
        Ok(P01Status::WrongSequence | P01Status::Initial) => ProfileStatus::WrongSequence,
    }
}

/// Parameters of the E2E state machine (DBC attributes `E2E_SM_*`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SmConfig {
    /// Number of last statuses the OK and error counts are taken over (1..=16).
    pub window_size: u8,
    pub min_ok_state_init: u8,
    pub max_error_state_init: u8,
    pub min_ok_state_valid: u8,
    pub max_error_state_valid: u8,
    pub min_ok_state_invalid: u8,
    pub max_error_state_invalid: u8,
}

/// `E2E_SMStateType`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SmState {
    NoData,
    Init,
    Valid,
    Invalid,
}

const MAX_WINDOW: usize = 16;

/// The E2E state machine (`E2E_SMCheck`) of one message.
#[derive(Debug, Clone, Copy)]
pub struct Sm {
    cfg: SmConfig,
    window: [ProfileStatus; MAX_WINDOW],
    next: usize,
    state: SmState,
}

impl Sm {
    /// `E2E_SMCheckInit`: no data, an empty window.
    pub fn new(cfg: SmConfig) -> Self {
        Sm {
            cfg,
            window: [ProfileStatus::NotAvailable; MAX_WINDOW],
            next: 0,
            state: SmState::NoData,
        }
    }

    pub fn state(&self) -> SmState {
        self.state
    }

    fn size(&self) -> usize {
        usize::from(self.cfg.window_size).clamp(1, MAX_WINDOW)
    }

    /// (OK count, error count) over the window.
    pub fn counts(&self) -> (u8, u8) {
        let w = &self.window[..self.size()];
        let n = |s| w.iter().filter(|x| **x == s).count() as u8;
        (n(ProfileStatus::Ok), n(ProfileStatus::Error))
    }

    /// `E2E_SMCheck`: adds a status and moves between the states.
    pub fn check(&mut self, status: ProfileStatus) -> SmState {
        if self.state == SmState::NoData {
            if !matches!(status, ProfileStatus::Error | ProfileStatus::NoNewData) {
                self.state = SmState::Init;
            }
            return self.state;
        }
        self.window[self.next] = status;
        self.next = (self.next + 1) % self.size();
        let (ok, err) = self.counts();
        let c = self.cfg;
        self.state = match self.state {
            SmState::Init if err <= c.max_error_state_init && ok >= c.min_ok_state_init => {
                SmState::Valid
            }
            SmState::Init if err > c.max_error_state_init => SmState::Invalid,
            SmState::Valid if err <= c.max_error_state_valid && ok >= c.min_ok_state_valid => {
                SmState::Valid
            }
            SmState::Invalid
                if err <= c.max_error_state_invalid && ok >= c.min_ok_state_invalid =>
            {
                SmState::Valid
            }
            SmState::Init => SmState::Init,
            _ => SmState::Invalid,
        };
        self.state
    }
}

/// What a receiver concluded about one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Outcome {
    pub status: P01Result,
    /// The state machine's state after this frame.
    pub state: SmState,
}

impl Outcome {
    /// The receiver acts on the frame: it is in sequence and the state machine VALID.
    pub fn act(&self) -> bool {
        self.state == SmState::Valid && map_status(self.status) == ProfileStatus::Ok
    }

    /// The INITIAL frame that starts a sequence (at start or after a reset): not acted
    /// on, but the normal start of the check, not a fault.
    pub fn is_start(&self) -> bool {
        self.status == Ok(P01Status::Initial)
    }

    /// Why the frame was not acted on (or "OK"), for logs and events: the profile
    /// status when it is not an OK one, else the state machine's state.
    pub fn name(&self) -> &'static str {
        match (self.status, self.state) {
            (Err(InputError), _) => "INPUTERR_WRONG",
            (Ok(P01Status::WrongCrc), _) => "WRONGCRC",
            (Ok(P01Status::Repeated), _) => "REPEATED",
            (Ok(P01Status::WrongSequence), _) => "WRONGSEQUENCE",
            (Ok(P01Status::NoNewData), _) => "NONEWDATA",
            (Ok(P01Status::Initial), _) => "INITIAL",
            (_, SmState::Valid) => "OK",
            (_, SmState::Init) => "SM_INIT",
            (_, SmState::Invalid) => "SM_INVALID",
            (_, SmState::NoData) => "SM_NODATA",
        }
    }
}

/// Counts of a receiver's outcomes.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct RxCounts {
    /// Frames acted on.
    pub acted: u64,
    pub wrong_crc: u64,
    pub repeated: u64,
    pub wrong_sequence: u64,
    pub initial: u64,
    /// Counter 15.
    pub input_error: u64,
    /// OK frames not acted on because the state machine was not VALID.
    pub not_valid: u64,
}

impl RxCounts {
    /// Every frame not acted on because of E2E but the INITIAL ones, which only start
    /// the sequence (so a healthy bus counts 0).
    pub fn dropped(&self) -> u64 {
        self.wrong_crc + self.repeated + self.wrong_sequence + self.input_error + self.not_valid
    }
}

/// The receiving side of profile 1 for one message: `E2E_P01Check` and the E2E state
/// machine on top, parameterised by the message's DBC attributes.
#[derive(Debug, Clone, Copy)]
pub struct Receiver {
    p01: P01Check,
    sm: Sm,
    counts: RxCounts,
}

impl Receiver {
    pub fn new(check: P01Config, sm: SmConfig) -> Self {
        Receiver {
            p01: P01Check::new(check),
            sm: Sm::new(sm),
            counts: RxCounts::default(),
        }
    }

    /// The receiver of message `M`, with its DBC parameters.
    pub fn for_message<M: Protected>() -> Self {
        Receiver::new(M::CHECK, M::SM)
    }

    /// Starts over (both inits) after a timeout, when the sender may have restarted.
    pub fn resync(&mut self) {
        self.p01 = P01Check::new(self.p01.cfg);
        self.sm = Sm::new(self.sm.cfg);
    }

    pub fn counts(&self) -> RxCounts {
        self.counts
    }

    pub fn state(&self) -> SmState {
        self.sm.state()
    }

    /// Checks a frame, runs the state machine and updates the counts.
    pub fn check<M: Protected>(&mut self, msg: &M) -> Outcome {
        let status = self.p01.check(Some(msg));
        let state = self.sm.check(map_status(status));
        let out = Outcome { status, state };
        let c = &mut self.counts;
        match status {
            _ if out.act() => c.acted += 1,
            Err(InputError) => c.input_error += 1,
            Ok(P01Status::WrongCrc) => c.wrong_crc += 1,
            Ok(P01Status::Repeated) => c.repeated += 1,
            Ok(P01Status::WrongSequence) => c.wrong_sequence += 1,
            Ok(P01Status::Initial) => c.initial += 1,
            Ok(_) => c.not_valid += 1,
        }
        out
    }
}

#[cfg(test)]
mod receiver_tests {
    use super::*;
    use crate::DrvInputs;
    use P01Status as S;

    fn frame(counter: u8) -> DrvInputs {
        let mut m = DrvInputs::zeroed();
        protect(&mut m, counter);
        m
    }

    fn bad_crc(counter: u8) -> DrvInputs {
        let mut m = frame(counter);
        m.set_drv_inputs_checksum_raw_val(m.drv_inputs_checksum_raw_val() ^ 0x55);
        m
    }

    /// A frame with counter 15 and a CRC that matches it.
    fn fifteen() -> DrvInputs {
        let mut m = DrvInputs::zeroed();
        m.set_drv_inputs_alive_counter_raw_val(15);
        m.set_drv_inputs_checksum_raw_val(crc(DrvInputs::E2E_DATA_ID, m.raw()));
        m
    }

    fn statuses(p: &mut P01Check, frames: &[DrvInputs]) -> Vec<P01Result> {
        frames.iter().map(|f| p.check(Some(f))).collect()
    }

    /// `E2E_P01Check` with the DBC's parameters, after frame 2 so 3 is in sequence.
    fn after_2() -> P01Check {
        let mut p = P01Check::new(DrvInputs::CHECK);
        assert_eq!(p.check(Some(&frame(2))), Ok(S::Initial));
        p
    }

    #[test]
    fn a_start_is_initial_then_ok() {
        let mut p = P01Check::new(DrvInputs::CHECK);
        assert_eq!(
            statuses(&mut p, &[frame(3), frame(4)]),
            [Ok(S::Initial), Ok(S::Ok)]
        );
    }

    #[test]
    fn statuses_of_the_issue_sequences() {
        let seqs: [(&[DrvInputs], &[P01Result]); 4] = [
            (
                &[frame(3), frame(4), frame(5)],
                &[Ok(S::Ok), Ok(S::Ok), Ok(S::Ok)],
            ),
            (&[frame(3), frame(3)], &[Ok(S::Ok), Ok(S::Repeated)]),
            (
                &[frame(3), frame(10), frame(4)],
                &[Ok(S::Ok), Ok(S::WrongSequence), Ok(S::Ok)],
            ),
            (
                &[frame(3), bad_crc(4), bad_crc(5), frame(6)],
                &[
                    Ok(S::Ok),
                    Ok(S::WrongCrc),
                    Ok(S::WrongCrc),
                    Ok(S::OkSomeLost),
                ],
            ),
        ];
        for (frames, want) in seqs {
            assert_eq!(statuses(&mut after_2(), frames), want);
        }
        let mut p = after_2();
        statuses(&mut p, &[frame(3), bad_crc(4), bad_crc(5), frame(6)]);
        assert_eq!(p.lost_data(), 2);
    }

    #[test]
    fn the_accepted_gap_widens_by_one_per_check() {
        // Right after 3 the gap may be 2 (one lost frame): 6 is out of sequence...
        let mut p = after_2();
        assert_eq!(
            statuses(&mut p, &[frame(3), frame(6)]),
            [Ok(S::Ok), Ok(S::WrongSequence)]
        );
        // ...but each check in between (4 bad CRCs) widens it by one: 8 is 5 ahead.
        let mut p = after_2();
        let bad: Vec<_> = (4..8).map(bad_crc).collect();
        statuses(&mut p, &[frame(3)]);
        statuses(&mut p, &bad);
        assert_eq!(p.check(Some(&frame(8))), Ok(S::OkSomeLost));
        // A check without a frame widens it too.
        let mut p = after_2();
        statuses(&mut p, &[frame(3)]);
        assert_eq!(p.check::<DrvInputs>(None), Ok(S::NoNewData));
        assert_eq!(p.check(Some(&frame(6))), Ok(S::OkSomeLost));
    }

    #[test]
    fn counter_15_is_an_input_error_that_leaves_the_state_alone() {
        let mut p = after_2();
        assert_eq!(
            statuses(&mut p, &[frame(3), fifteen(), frame(4)]),
            [Ok(S::Ok), Err(InputError), Ok(S::Ok)]
        );
        assert_eq!(map_status(Err(InputError)), ProfileStatus::Error);
    }

    #[test]
    fn a_sync_counter_adopts_the_jump_and_reports_sync() {
        let cfg = P01Config {
            sync_counter_init: 2,
            ..DrvInputs::CHECK
        };
        let mut p = P01Check::new(cfg);
        let got = statuses(
            &mut p,
            &[
                frame(2),
                frame(3),
                frame(10),
                frame(11),
                frame(12),
                frame(13),
            ],
        );
        let want = [S::Initial, S::Ok, S::WrongSequence, S::Sync, S::Sync, S::Ok].map(Ok);
        assert_eq!(got, want);
    }

    #[test]
    fn one_forged_counter_jump_costs_exactly_the_forged_frame() {
        let mut r = Receiver::for_message::<DrvInputs>();
        let mut acted = vec![];
        for c in 0..30u8 {
            let genuine = frame(c % 15);
            acted.push((c, r.check(&genuine).act()));
            if c == 5 {
                // Valid CRC, other data, a counter 5 ahead.
                let mut forged = DrvInputs::zeroed();
                forged.set_drv_throttle_pedal_raw_val(999);
                protect(&mut forged, 10);
                let o = r.check(&forged);
                assert_eq!((o.act(), o.name()), (false, "WRONGSEQUENCE"));
            }
        }
        // Only the INITIAL frame at the start and the forged one are not acted on.
        let not_acted: Vec<u8> = acted.iter().filter(|(_, a)| !a).map(|(c, _)| *c).collect();
        assert_eq!(not_acted, [0]);
        let n = r.counts();
        assert_eq!(
            (n.acted, n.initial, n.wrong_sequence, n.dropped()),
            (29, 1, 1, 1)
        );
    }

    #[test]
    fn the_state_machine_is_valid_at_the_second_frame() {
        let mut r = Receiver::for_message::<DrvInputs>();
        assert_eq!(r.state(), SmState::NoData);
        let a = r.check(&frame(0));
        assert_eq!(
            (a.state, a.act(), a.name()),
            (SmState::Init, false, "INITIAL")
        );
        let b = r.check(&frame(1));
        assert_eq!((b.state, b.act(), b.name()), (SmState::Valid, true, "OK"));
        // Wrong CRCs before any good frame keep it in NODATA.
        let mut r = Receiver::for_message::<DrvInputs>();
        r.check(&bad_crc(0));
        assert_eq!(r.state(), SmState::NoData);
    }

    /// Acted-on flags of `frames` fed to a receiver that is VALID after 0, 1, 2.
    fn acted(frames: &[DrvInputs]) -> Vec<bool> {
        let mut r = Receiver::for_message::<DrvInputs>();
        for c in 0..3 {
            r.check(&frame(c));
        }
        frames.iter().map(|f| r.check(f).act()).collect()
    }

    #[test]
    fn two_wrong_crcs_in_the_window_keep_valid_three_make_invalid() {
        let two = acted(&[bad_crc(3), bad_crc(4), frame(5), frame(6)]);
        assert_eq!(two, [false, false, true, true]);
        // Three: INVALID; 6, 7 leave errors in the window of 4; 8 is the third good frame.
        let three = acted(&[
            bad_crc(3),
            bad_crc(4),
            bad_crc(5),
            frame(6),
            frame(7),
            frame(8),
        ]);
        assert_eq!(three, [false, false, false, false, false, true]);
    }

    #[test]
    fn resync_starts_over_with_an_initial_frame() {
        let mut r = Receiver::for_message::<DrvInputs>();
        r.check(&frame(0));
        r.check(&frame(1));
        r.resync();
        assert_eq!(r.state(), SmState::NoData);
        let o = r.check(&frame(9));
        assert_eq!((o.status, o.state), (Ok(S::Initial), SmState::Init));
        assert!(r.check(&frame(10)).act());
    }

    #[test]
    fn the_parameters_are_the_dbc_attribute_defaults() {
        let dbc = include_str!("../dct.dbc");
        let default = |name: &str| -> u8 {
            let key = format!("BA_DEF_DEF_ \"{name}\" ");
            let line = dbc.lines().find(|l| l.starts_with(&key)).unwrap();
            line[key.len()..].trim_end_matches(';').parse().unwrap()
        };
        let c = DrvInputs::CHECK;
        assert_eq!(c.max_delta_counter_init, default("E2E_MaxDeltaCounterInit"));
        assert_eq!(
            c.max_no_new_or_repeated_data,
            default("E2E_MaxNoNewOrRepeatedData")
        );
        assert_eq!(c.sync_counter_init, default("E2E_SyncCounterInit"));
        let s = crate::TcuGearCmd::SM;
        assert_eq!(s.window_size, default("E2E_SM_WindowSize"));
        assert_eq!(s.min_ok_state_init, default("E2E_SM_MinOkStateInit"));
        assert_eq!(
            s.max_error_state_valid,
            default("E2E_SM_MaxErrorStateValid")
        );
        assert_eq!(s.min_ok_state_invalid, default("E2E_SM_MinOkStateInvalid"));
        assert_eq!(
            s.max_error_state_invalid,
            default("E2E_SM_MaxErrorStateInvalid")
        );
    }
}
