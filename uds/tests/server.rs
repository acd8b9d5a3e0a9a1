//! The server's answers, byte for byte, against a stand-in application.
use dct_uds::{
    status, Addressing, Application, Description, RoutineState, Server, Timestamp, Value,
};
use std::collections::BTreeMap;
use std::time::Duration;

const PHYS: Addressing = Addressing::Physical;
const FUNC: Addressing = Addressing::Functional;

#[derive(Default)]
struct Ecu {
    dtcs: BTreeMap<String, u8>,
    cleared: Vec<Option<String>>,
    written: Vec<(String, Vec<u8>)>,
    numbers: Vec<(String, f64)>,
    /// Motor 1's angle while a tester controls it; `io_refused` makes 0x2F fail 0x22.
    io: Option<f64>,
    io_refused: bool,
    /// The kiss-point learning's state; `routine_refused` makes a start fail 0x22.
    routine: Option<RoutineState>,
    routine_refused: bool,
}

impl Application for Ecu {
    fn value(&self, did: &str) -> Option<Value> {
        match did {
            "VIN" => Some(Value::Text(b"WDCT0EMULATOR0001".to_vec())),
            "EngineSpeed" => Some(Value::Number(2000.0)),
            "GearActual" => Some(Value::Number(2.0)),
            "GearRatio" => Some(Value::Number(8.123)),
            "VehicleSpeed" => Some(Value::Number(49.6)),
            "KissPointAngle" => Some(Value::Number(-1.5)),
            "Motor1Angle" => Some(Value::Number(self.io.unwrap_or(0.25))),
            "Clutch1KissPoint" => Some(Value::Number(8.61)),
            "Clutch2KissPoint" => Some(Value::Number(9.03)),
            _ => None,
        }
    }
    fn dtc_status(&self, name: &str) -> u8 {
        self.dtcs.get(name).copied().unwrap_or(0)
    }
    fn write_value(&mut self, _now: Timestamp, did: &str, data: &[u8]) -> Result<(), u8> {
        if data.contains(&b'O') {
            return Err(0x31);
        }
        self.written.push((did.to_owned(), data.to_vec()));
        Ok(())
    }
    fn dtc_snapshot(&self, name: &str, did: &str) -> Option<Value> {
        self.dtcs.get(name)?;
        match did {
            "VehicleSpeed" => Some(Value::Number(71.5)),
            "GearActual" => Some(Value::Number(3.0)),
            "ShiftPhase" => Some(Value::Number(0.0)),
            "OperatingTime" => Some(Value::Number(12.345)),
            _ => None,
        }
    }
    fn dtc_extended_data(&self, name: &str, record: &str) -> Option<u32> {
        self.dtcs.get(name)?;
        (record == "OccurrenceCounter").then_some(300)
    }
    fn write_number(&mut self, _now: Timestamp, did: &str, value: f64) -> Result<(), u8> {
        self.numbers.push((did.to_owned(), value));
        Ok(())
    }
    fn io_control(&mut self, _now: Timestamp, did: &str, adjust: Option<f64>) -> Result<(), u8> {
        assert_eq!(did, "Motor1Angle");
        if self.io_refused {
            return Err(0x22);
        }
        self.io = adjust;
        Ok(())
    }
    fn routine_start(&mut self, _now: Timestamp, routine: &str) -> Result<(), u8> {
        assert_eq!(routine, "LearnKissPoints");
        if self.routine_refused {
            return Err(0x22);
        }
        self.routine = Some(RoutineState::Running);
        Ok(())
    }
    fn routine_stop(&mut self, _now: Timestamp, _routine: &str) -> Result<(), u8> {
        self.routine = Some(RoutineState::Stopped);
        Ok(())
    }
    fn routine_state(&self, _routine: &str) -> RoutineState {
        self.routine.unwrap_or(RoutineState::NotRun)
    }
    fn clear_dtcs(&mut self, _now: Timestamp, name: Option<&str>) {
        self.cleared.push(name.map(str::to_owned));
        match name {
            None => self.dtcs.clear(),
            Some(n) => {
                self.dtcs.remove(n);
            }
        }
    }
}

fn ms(n: u64) -> Timestamp {
    Duration::from_millis(n)
}

struct Rig {
    server: Server,
    ecu: Ecu,
}

impl Rig {
    fn new() -> Rig {
        Rig {
            server: Server::new(Description::tcu(), 7),
            ecu: Ecu::default(),
        }
    }
    fn ask(&mut self, now: Timestamp, req: &[u8]) -> Option<Vec<u8>> {
        self.server.handle_request(now, req, PHYS, &mut self.ecu)
    }
    fn ask_func(&mut self, now: Timestamp, req: &[u8]) -> Option<Vec<u8>> {
        self.server.handle_request(now, req, FUNC, &mut self.ecu)
    }
    fn nrc(&mut self, now: Timestamp, req: &[u8]) -> u8 {
        match self.ask(now, req).as_deref() {
            Some([0x7F, sid, code]) if *sid == req[0] => *code,
            other => panic!("{req:02X?}: no NRC but {other:02X?}"),
        }
    }
    fn unlock(&mut self, now: Timestamp) {
        let seed = self.ask(now, &[0x27, 0x01]).expect("seed");
        let seed = u32::from_be_bytes([seed[2], seed[3], seed[4], seed[5]]);
        let key = self
            .server
            .description()
            .security_level(1)
            .expect("level")
            .key(seed);
        let mut req = vec![0x27, 0x02];
        req.extend_from_slice(&key.to_be_bytes());
        assert_eq!(self.ask(now, &req), Some(vec![0x67, 0x02]));
    }
}

#[test]
fn session_control_states_p2_and_p2_star_and_refuses_programming() {
    let mut r = Rig::new();
    // 50 ms and 5000 ms (in 10 ms units: 0x01F4), the values ISO 14229-2 suggests.
    assert_eq!(
        r.ask(ms(0), &[0x10, 0x03]),
        Some(vec![0x50, 0x03, 0x00, 0x32, 0x01, 0xF4])
    );
    assert_eq!(r.server.session(), 0x03);
    assert_eq!(r.nrc(ms(1), &[0x10, 0x02]), 0x22);
    assert_eq!(r.nrc(ms(1), &[0x10, 0x05]), 0x12);
    assert_eq!(r.nrc(ms(1), &[0x10]), 0x13);
    assert_eq!(r.nrc(ms(1), &[0x10, 0x01, 0x00]), 0x13);
    assert_eq!(r.ask(ms(2), &[0x10, 0x81]), None, "suppressPosRsp");
    assert_eq!(r.server.session(), 0x01);
}

#[test]
fn tester_present_and_the_functional_suppression_of_nrcs() {
    let mut r = Rig::new();
    assert_eq!(r.ask(ms(0), &[0x3E, 0x00]), Some(vec![0x7E, 0x00]));
    assert_eq!(r.ask(ms(0), &[0x3E, 0x80]), None);
    assert_eq!(r.ask_func(ms(0), &[0x3E, 0x00]), Some(vec![0x7E, 0x00]));
    assert_eq!(r.nrc(ms(0), &[0x3E, 0x01]), 0x12);
    assert_eq!(r.nrc(ms(0), &[0x3E, 0x00, 0x00]), 0x13);
    assert_eq!(r.nrc(ms(0), &[0x23, 0x14, 0xFF, 0x00]), 0x11);
    assert_eq!(
        r.nrc(ms(0), &[0x27, 0x01]),
        0x7F,
        "SecurityAccess only in extended"
    );
    // Functionally: no 0x11, 0x12, 0x7F; 0x13 still answers.
    assert_eq!(r.ask_func(ms(0), &[0x23, 0x14, 0xFF, 0x00]), None);
    assert_eq!(r.ask_func(ms(0), &[0x3E, 0x01]), None);
    assert_eq!(r.ask_func(ms(0), &[0x27, 0x01]), None);
    assert_eq!(
        r.ask_func(ms(0), &[0x3E, 0x00, 0x00]),
        Some(vec![0x7F, 0x3E, 0x13])
    );
}

#[test]
fn s3_falls_back_to_default_5_s_after_the_last_request() {
    let mut r = Rig::new();
    r.ask(ms(0), &[0x10, 0x03]);
    assert_eq!(r.server.poll_timeout(), Some(ms(5000)));
    r.ask(ms(4000), &[0x3E, 0x80]);
    assert_eq!(r.server.poll_timeout(), Some(ms(9000)));
    r.server.handle_timeout(ms(8999));
    assert_eq!(r.server.session(), 0x03);
    r.server.handle_timeout(ms(9000));
    assert_eq!(r.server.session(), 0x01);
    assert_eq!(r.server.poll_timeout(), None);
}

#[test]
fn security_access_sequence_lockout_and_delay_are_exact() {
    let mut r = Rig::new();
    r.ask(ms(0), &[0x10, 0x03]);
    assert_eq!(
        r.nrc(ms(1), &[0x27, 0x02, 1, 2, 3, 4]),
        0x24,
        "key without a seed"
    );
    let wrong = |r: &mut Rig, t| {
        let s = r.ask(ms(t), &[0x27, 0x01]).expect("seed");
        assert_eq!(s.len(), 6);
        assert_ne!(s[2..], [0, 0, 0, 0], "a locked server sends a nonzero seed");
        r.nrc(ms(t), &[0x27, 0x02, 0, 0, 0, 0])
    };
    assert_eq!(wrong(&mut r, 10), 0x35);
    // An empty key is malformed, never a key; it does use up the seed.
    r.ask(ms(20), &[0x27, 0x01]);
    assert_eq!(r.nrc(ms(20), &[0x27, 0x02]), 0x13);
    assert_eq!(r.nrc(ms(20), &[0x27, 0x02, 0, 0, 0, 0]), 0x24);
    assert_eq!(wrong(&mut r, 30), 0x35);
    assert_eq!(wrong(&mut r, 40), 0x36);
    // 10 s delay from the third wrong key, to the millisecond.
    assert_eq!(r.nrc(ms(41), &[0x27, 0x01]), 0x37);
    assert_eq!(
        r.server.poll_timeout(),
        Some(ms(5041)),
        "S3 first (3E keeps it)"
    );
    for t in (1000..10040).step_by(1000) {
        r.ask(ms(t), &[0x3E, 0x80]);
    }
    assert_eq!(r.nrc(ms(10039), &[0x27, 0x01]), 0x37);
    r.unlock(ms(10040));
    assert_eq!(r.server.unlocked(), Some(0x01));
    assert_eq!(
        r.ask(ms(10041), &[0x27, 0x01]),
        Some(vec![0x67, 0x01, 0, 0, 0, 0])
    );
    // A session change locks again.
    r.ask(ms(10042), &[0x10, 0x03]);
    assert_eq!(r.server.unlocked(), None);
    assert_eq!(r.nrc(ms(10043), &[0x27, 0x03]), 0x12);
}

#[test]
fn seeds_differ_between_requests_and_repeat_for_the_same_inputs() {
    let seeds = || {
        let mut r = Rig::new();
        r.ask(ms(0), &[0x10, 0x03]);
        (1..=20)
            .map(|t| r.ask(ms(t), &[0x27, 0x01]).expect("seed"))
            .collect::<Vec<_>>()
    };
    let a = seeds();
    let mut distinct = a.clone();
    distinct.sort();
    distinct.dedup();
    assert_eq!(distinct.len(), 20);
    assert_eq!(a, seeds());
}

#[test]
fn read_data_serves_several_dids_and_leaves_out_those_of_other_sessions() {
    let mut r = Rig::new();
    let mut want = vec![0x62, 0xF1, 0x90];
    want.extend_from_slice(b"WDCT0EMULATOR0001");
    want.extend_from_slice(&[0x01, 0x10, 0x1F, 0x40, 0x01, 0x00, 0x02]);
    assert_eq!(
        r.ask(ms(0), &[0x22, 0xF1, 0x90, 0x01, 0x10, 0x01, 0x00]),
        Some(want)
    );
    assert_eq!(
        r.ask(ms(0), &[0x22, 0xF1, 0x86]),
        Some(vec![0x62, 0xF1, 0x86, 0x01])
    );
    // KissPointAngle only in extended: alone 0x31, with another DID left out.
    assert_eq!(r.nrc(ms(0), &[0x22, 0x01, 0x30]), 0x31);
    assert_eq!(
        r.ask(ms(0), &[0x22, 0x01, 0x30, 0x01, 0x00]),
        Some(vec![0x62, 0x01, 0x00, 0x02])
    );
    assert_eq!(r.nrc(ms(0), &[0x22, 0x12, 0x34]), 0x31);
    assert_eq!(r.nrc(ms(0), &[0x22, 0xF1]), 0x13);
    assert_eq!(r.nrc(ms(0), &[0x22]), 0x13);
    assert_eq!(r.nrc(ms(0), &[0x22; 35]), 0x13, "17 DIDs");
    r.ask(ms(1), &[0x10, 0x03]);
    assert_eq!(
        r.ask(ms(1), &[0x22, 0x01, 0x30, 0xF1, 0x86]),
        Some(vec![0x62, 0x01, 0x30, 0xFF, 0x6A, 0xF1, 0x86, 0x03])
    );
    // A described DID the application cannot serve.
    assert_eq!(r.nrc(ms(1), &[0x22, 0x01, 0x11]), 0x22);
}

#[test]
fn dtc_information_and_clearing() {
    let mut r = Rig::new();
    use status::*;
    let healed =
        TEST_FAILED_THIS_OPERATION_CYCLE | PENDING | CONFIRMED | TEST_FAILED_SINCE_LAST_CLEAR;
    let present = healed | TEST_FAILED;
    r.ecu.dtcs.insert("PlantStatusLost".into(), present);
    r.ecu.dtcs.insert("GearImplausible".into(), healed);
    assert_eq!(
        r.ask(ms(0), &[0x19, 0x01, 0xFF]),
        Some(vec![0x59, 0x01, 0xFF, 0x01, 0x00, 0x02])
    );
    assert_eq!(
        r.ask(ms(0), &[0x19, 0x01, 0x01]),
        Some(vec![0x59, 0x01, 0xFF, 0x01, 0x00, 0x01])
    );
    assert_eq!(
        r.ask(ms(0), &[0x19, 0x02, 0x08]),
        Some(vec![
            0x59, 0x02, 0xFF, 0xC1, 0x00, 0x00, 0x2F, 0xC4, 0x02, 0x00, 0x2E
        ])
    );
    assert_eq!(
        r.ask(ms(0), &[0x19, 0x0A]),
        Some(vec![
            0x59, 0x0A, 0xFF, 0x06, 0x03, 0x00, 0x00, 0x09, 0x00, 0x00, 0x00, 0xC1, 0x00, 0x00,
            0x2F, 0xC1, 0x40, 0x00, 0x00, 0xC4, 0x02, 0x00, 0x2E
        ])
    );
    assert_eq!(r.nrc(ms(0), &[0x19, 0x02]), 0x13);
    assert_eq!(r.nrc(ms(0), &[0x19, 0x0A, 0x00]), 0x13);
    assert_eq!(r.nrc(ms(0), &[0x19, 0x42, 0x00]), 0x12);
    assert_eq!(r.nrc(ms(0), &[0x14, 0xC1, 0x23, 0x00]), 0x31);
    assert_eq!(r.nrc(ms(0), &[0x14, 0xFF, 0xFF]), 0x13);
    // MemorySelection (ISO 14229-1:2020): the one memory 00, another is out of range.
    assert_eq!(r.nrc(ms(0), &[0x14, 0xFF, 0xFF, 0xFF, 0x01]), 0x31);
    assert_eq!(r.nrc(ms(0), &[0x14, 0xFF, 0xFF, 0xFF, 0x00, 0x00]), 0x13);
    assert!(r.ecu.cleared.is_empty());
    assert_eq!(
        r.ask(ms(0), &[0x14, 0xC4, 0x02, 0x00, 0x00]),
        Some(vec![0x54])
    );
    assert_eq!(
        r.ask(ms(0), &[0x19, 0x01, 0xFF]),
        Some(vec![0x59, 0x01, 0xFF, 0x01, 0x00, 0x01])
    );
    assert_eq!(r.ask(ms(0), &[0x14, 0xFF, 0xFF, 0xFF]), Some(vec![0x54]));
    assert_eq!(
        r.ecu.cleared,
        vec![Some("GearImplausible".to_owned()), None]
    );
    assert_eq!(
        r.ask(ms(0), &[0x19, 0x01, 0xFF]),
        Some(vec![0x59, 0x01, 0xFF, 0x01, 0x00, 0x00])
    );
}

#[test]
fn every_listed_service_is_built() {
    let mut r = Rig::new();
    r.ask(ms(0), &[0x10, 0x03]);
    let sids: Vec<u8> = r
        .server
        .description()
        .services
        .iter()
        .map(|s| s.id)
        .collect();
    for sid in sids {
        let resp = r.ask(ms(1), &[sid]).expect("an answer");
        assert_ne!(
            resp,
            vec![0x7F, sid, 0x11],
            "0x{sid:02X} is listed but answers 0x11"
        );
    }
}

/// 100 000 random requests (lengths 0..4095, SIDs biased to the listed ones): no
/// panic, and every physical answer is a positive response to the SID or a 3-byte
/// NRC; no answer only for an empty request or a suppressPosRsp bit.
#[test]
fn random_requests_get_well_formed_answers() {
    let mut r = Rig::new();
    let mut x: u64 = 0x1234_5678_9ABC_DEF1;
    let mut next = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let sids = [
        0x10, 0x3E, 0x22, 0x27, 0x19, 0x14, 0x11, 0x28, 0x85, 0x2E, 0x2F, 0x01, 0x03, 0x07, 0x0A,
    ];
    for i in 0..100_000u64 {
        let len = match next() % 4 {
            0 => (next() % 4096) as usize,
            _ => (next() % 8) as usize,
        };
        let mut req: Vec<u8> = (0..len).map(|_| next() as u8).collect();
        if len > 0 && next() % 2 == 0 {
            req[0] = sids[(next() % sids.len() as u64) as usize];
        }
        let now = ms(i);
        match r.ask(now, &req) {
            None => assert!(
                req.is_empty()
                    || ([0x10, 0x3E, 0x27, 0x11, 0x28, 0x85].contains(&req[0])
                        && req.len() >= 2
                        && req[1] & 0x80 != 0),
                "{req:02X?}: no answer"
            ),
            Some(resp) if resp[0] == 0x7F => {
                assert_eq!(resp.len(), 3);
                assert_eq!(resp[1], req[0]);
            }
            Some(resp) => assert_eq!(resp[0], req[0] + 0x40, "{req:02X?} -> {resp:02X?}"),
        }
    }
}

#[test]
fn ecu_reset_is_asked_for_once_and_keeps_a_running_security_delay() {
    let mut r = Rig::new();
    assert_eq!(r.ask(ms(0), &[0x11, 0x01]), Some(vec![0x51, 0x01]));
    assert_eq!(r.server.take_reset(), Some(dct_uds::Reset::Hard));
    assert_eq!(r.server.take_reset(), None);
    assert_eq!(r.ask(ms(0), &[0x11, 0x83]), None, "suppressPosRsp");
    assert_eq!(r.server.take_reset(), Some(dct_uds::Reset::Soft));
    assert_eq!(r.nrc(ms(0), &[0x11, 0x02]), 0x12);
    assert_eq!(r.nrc(ms(0), &[0x11, 0x01, 0x00]), 0x13);
    assert_eq!(
        r.server.take_reset(),
        None,
        "refused requests ask for nothing"
    );
    // Three wrong keys, then a reset: still 0x37, and the session is default.
    r.ask(ms(1), &[0x10, 0x03]);
    for _ in 0..3 {
        r.ask(ms(2), &[0x27, 0x01]);
        r.ask(ms(2), &[0x27, 0x02, 0, 0, 0, 0]);
    }
    let mut s = r.server.restarted();
    assert_eq!(s.session(), 0x01);
    s.handle_request(ms(3), &[0x10, 0x03], PHYS, &mut r.ecu);
    assert_eq!(
        s.handle_request(ms(4), &[0x27, 0x01], PHYS, &mut r.ecu),
        Some(vec![0x7F, 0x27, 0x37])
    );
}

#[test]
fn communication_control_and_dtc_setting_end_with_the_session() {
    let mut r = Rig::new();
    assert_eq!(r.nrc(ms(0), &[0x28, 0x01, 0x01]), 0x7F, "extended only");
    r.ask(ms(0), &[0x10, 0x03]);
    assert_eq!(r.ask(ms(1), &[0x28, 0x01, 0x01]), Some(vec![0x68, 0x01]));
    assert!(!r.server.normal_tx_enabled());
    assert_eq!(
        r.nrc(ms(1), &[0x28, 0x01, 0x02]),
        0x31,
        "NM only: no NM here"
    );
    assert_eq!(r.nrc(ms(1), &[0x28, 0x02, 0x01]), 0x12);
    assert_eq!(r.nrc(ms(1), &[0x28, 0x00]), 0x13);
    assert_eq!(r.ask(ms(2), &[0x85, 0x02]), Some(vec![0xC5, 0x02]));
    assert!(!r.server.dtc_setting_on());
    assert_eq!(r.nrc(ms(2), &[0x85, 0x03]), 0x12);
    assert_eq!(r.nrc(ms(2), &[0x85, 0x01, 0xC1, 0x00, 0x00]), 0x31);
    assert_eq!(r.nrc(ms(2), &[0x85, 0x01, 0xFF]), 0x13);
    // S3 ends the extended session and both with it.
    r.server.handle_timeout(ms(5002));
    assert!(r.server.normal_tx_enabled() && r.server.dtc_setting_on());
    r.ask(ms(5003), &[0x10, 0x03]);
    r.ask(ms(5003), &[0x28, 0x81, 0x03]);
    assert!(!r.server.normal_tx_enabled());
    r.ask(ms(5004), &[0x28, 0x00, 0x01]);
    assert!(r.server.normal_tx_enabled());
}

#[test]
fn snapshot_and_extended_data_records() {
    let mut r = Rig::new();
    use status::*;
    let healed =
        TEST_FAILED_THIS_OPERATION_CYCLE | PENDING | CONFIRMED | TEST_FAILED_SINCE_LAST_CLEAR;
    r.ecu.dtcs.insert("PlantStatusLost".into(), healed);
    // 71.5 km/h at 0.01: 7150 = 0x1BEE; gear 3; phase 0; 12.345 s at 1 ms: 12345 = 0x3039.
    let record = [
        0x01, 0x04, 0x01, 0x15, 0x1B, 0xEE, 0x01, 0x00, 0x03, 0x01, 0x02, 0x00, 0x01, 0x50, 0x00,
        0x00, 0x30, 0x39,
    ];
    let mut want = vec![0x59, 0x04, 0xC1, 0x00, 0x00, 0x2E];
    want.extend_from_slice(&record);
    assert_eq!(
        r.ask(ms(0), &[0x19, 0x04, 0xC1, 0x00, 0x00, 0x01]),
        Some(want.clone())
    );
    assert_eq!(
        r.ask(ms(0), &[0x19, 0x04, 0xC1, 0x00, 0x00, 0xFF]),
        Some(want)
    );
    // A DTC without a snapshot: its number and status only.
    assert_eq!(
        r.ask(ms(0), &[0x19, 0x04, 0xC4, 0x02, 0x00, 0x01]),
        Some(vec![0x59, 0x04, 0xC4, 0x02, 0x00, 0x00])
    );
    assert_eq!(
        r.nrc(ms(0), &[0x19, 0x04, 0xC4, 0x02, 0x00, 0x02]),
        0x31,
        "no record 02"
    );
    assert_eq!(
        r.nrc(ms(0), &[0x19, 0x04, 0xC4, 0x02, 0x01, 0x01]),
        0x31,
        "no such DTC"
    );
    assert_eq!(r.nrc(ms(0), &[0x19, 0x04, 0xC1, 0x00, 0x00]), 0x13);
    // The occurrence counter saturates at its one byte.
    let ext = r.ask(ms(0), &[0x19, 0x06, 0xC1, 0x00, 0x00, 0xFF]);
    assert_eq!(
        ext,
        Some(vec![0x59, 0x06, 0xC1, 0x00, 0x00, 0x2E, 0x01, 0xFF])
    );
    let none = r.ask(ms(0), &[0x19, 0x06, 0xC1, 0x40, 0x00, 0x01]);
    assert_eq!(none, Some(vec![0x59, 0x06, 0xC1, 0x40, 0x00, 0x00]));
    assert_eq!(r.nrc(ms(0), &[0x19, 0x06, 0xC1, 0x00, 0x00, 0x05]), 0x31);
    assert_eq!(
        r.nrc(ms(0), &[0x19, 0x06, 0xC1, 0x00, 0x00, 0x01, 0x00]),
        0x13
    );
}

#[test]
fn write_data_needs_extended_session_security_and_the_exact_length() {
    let mut r = Rig::new();
    let mut req = vec![0x2E, 0xF1, 0x90];
    req.extend_from_slice(b"WDB2030461A123456");
    assert_eq!(r.nrc(ms(0), &req), 0x7F, "not in default");
    r.ask(ms(0), &[0x10, 0x03]);
    assert_eq!(r.nrc(ms(1), &req), 0x33, "locked");
    assert_eq!(r.nrc(ms(1), &[0x2E, 0xF1, 0x90]), 0x13);
    assert_eq!(
        r.nrc(ms(1), &[0x2E, 0x01, 0x10, 0x00, 0x00]),
        0x31,
        "read-only DID"
    );
    r.unlock(ms(2));
    assert_eq!(r.nrc(ms(3), &req[..19]), 0x13);
    let mut bad = req.clone();
    bad[19] = b'O';
    assert_eq!(r.nrc(ms(3), &bad), 0x31, "refused by the application");
    assert_eq!(r.ask(ms(3), &req), Some(vec![0x6E, 0xF1, 0x90]));
    assert_eq!(
        r.ecu.written,
        vec![("VIN".to_owned(), b"WDB2030461A123456".to_vec())]
    );
    // A number: its value, within the description's write_range (KissPointAngle,
    // sint x 0.01 rad, 6..11 rad).
    assert_eq!(
        r.ask(ms(4), &[0x2E, 0x01, 0x30, 0x02, 0xEE]),
        Some(vec![0x6E, 0x01, 0x30])
    );
    assert_eq!(r.ecu.numbers, vec![("KissPointAngle".to_owned(), 7.5)]);
    assert_eq!(
        r.nrc(ms(4), &[0x2E, 0x01, 0x30, 0x04, 0x4D]),
        0x31,
        "11.01 rad"
    );
    assert_eq!(
        r.nrc(ms(4), &[0x2E, 0x01, 0x30, 0x02, 0x57]),
        0x31,
        "5.99 rad"
    );
    assert_eq!(
        r.nrc(ms(4), &[0x2E, 0x01, 0x30, 0xFF, 0x38]),
        0x31,
        "-2 rad"
    );
    assert_eq!(r.nrc(ms(4), &[0x2E, 0x01, 0x30, 0x02]), 0x13);
}

/// OBD-II service 01 with the encodings of SAE J1979 (rpm = (256 A + B) / 4, speed = A
/// km/h), the "PIDs supported" chain up to A4's range, and no answer to what is not
/// served when asked functionally.
#[test]
fn obd_current_data_and_the_supported_pids() {
    let mut r = Rig::new();
    // 2000 rpm: 8000 = 1F 40; 49.6 km/h: 50 = 32.
    assert_eq!(
        r.ask_func(ms(0), &[0x01, 0x0C, 0x0D]),
        Some(vec![0x41, 0x0C, 0x1F, 0x40, 0x0D, 0x32])
    );
    // 2nd gear, overall ratio 8.123 (8123 = 1F BB); both support bits.
    assert_eq!(
        r.ask_func(ms(1), &[0x01, 0xA4]),
        Some(vec![0x41, 0xA4, 0x03, 0x20, 0x1F, 0xBB])
    );
    // 00: 0C, 0D and the next range (20); 20, 40, 60, 80: the next range only; A0: A4.
    assert_eq!(
        r.ask_func(ms(2), &[0x01, 0x00, 0x20, 0x40]),
        Some(vec![
            0x41, 0x00, 0x00, 0x18, 0x00, 0x01, 0x20, 0x00, 0x00, 0x00, 0x01, 0x40, 0x00, 0x00,
            0x00, 0x01
        ])
    );
    assert_eq!(
        r.ask_func(ms(3), &[0x01, 0x60, 0x80, 0xA0, 0xC0]),
        Some(vec![
            0x41, 0x60, 0x00, 0x00, 0x00, 0x01, 0x80, 0x00, 0x00, 0x00, 0x01, 0xA0, 0x10, 0x00,
            0x00, 0x00
        ])
    );
    // Not served PIDs are left out; none served, or a bad length: silence (functional),
    // 7F 01 12 (physical).
    assert_eq!(
        r.ask_func(ms(4), &[0x01, 0x05, 0x0D]),
        Some(vec![0x41, 0x0D, 0x32])
    );
    for bad in [
        &[0x01][..],
        &[0x01, 0x05],
        &[0x01, 0x0D, 0x0D, 0x0D, 0x0D, 0x0D, 0x0D, 0x0D],
    ] {
        assert_eq!(r.ask_func(ms(5), bad), None, "{bad:02X?}");
        assert_eq!(r.nrc(ms(5), bad), 0x12, "{bad:02X?}");
    }
    // Services OBD has but this ECU does not serve are UDS's: 0x11, silent when functional.
    assert_eq!(r.nrc(ms(6), &[0x02, 0x00]), 0x11);
    assert_eq!(r.ask_func(ms(6), &[0x09, 0x02]), None);
}

/// OBD-II services 03, 07 and 0A: the DTCs by status bit, each as its two ISO 15031-6
/// bytes (C10000 is U0100, 060300 is P0603), after a count byte.
#[test]
fn obd_dtc_services_list_the_codes_by_status() {
    let mut r = Rig::new();
    assert_eq!(r.ask_func(ms(0), &[0x03]), Some(vec![0x43, 0x00]));
    r.ecu.dtcs.insert(
        "PlantStatusLost".into(),
        status::CONFIRMED | status::WARNING_INDICATOR_REQUESTED,
    );
    r.ecu
        .dtcs
        .insert("NvmCorrupt".into(), status::PENDING | status::CONFIRMED);
    r.ecu.dtcs.insert(
        "GearImplausible".into(),
        status::TEST_FAILED_SINCE_LAST_CLEAR,
    );
    assert_eq!(
        r.ask_func(ms(1), &[0x03]),
        Some(vec![0x43, 0x02, 0xC1, 0x00, 0x06, 0x03])
    );
    assert_eq!(r.ask(ms(2), &[0x07]), Some(vec![0x47, 0x01, 0x06, 0x03]));
    assert_eq!(r.ask(ms(3), &[0x0A]), Some(vec![0x4A, 0x01, 0xC1, 0x00]));
    assert_eq!(r.nrc(ms(4), &[0x03, 0x00]), 0x12);
    assert_eq!(r.ask_func(ms(4), &[0x07, 0x00]), None);
}

/// An OBD request is no UDS request: it does not keep a non-default session alive.
#[test]
fn obd_requests_leave_the_s3_timer_alone() {
    let mut r = Rig::new();
    assert_eq!(r.ask(ms(0), &[0x10, 0x03]).map(|v| v[0]), Some(0x50));
    for t in (1000..=6000).step_by(1000) {
        r.ask(ms(t), &[0x01, 0x0D]);
    }
    assert_eq!(
        r.ask(ms(6001), &[0x22, 0xF1, 0x86]),
        Some(vec![0x62, 0xF1, 0x86, 0x01])
    );
}

/// 0x2F on motor 1's angle (DID 0124, sint x 0.01 rad, 0..36 rad): the session, the
/// security level, the DID, the option, the length, the range, the conditions, in
/// that order; the answer gives the value after the change.
#[test]
fn io_control_adjusts_and_returns_and_checks_in_order() {
    let mut r = Rig::new();
    let adjust = [0x2F, 0x01, 0x24, 0x03, 0x03, 0xE8]; // 10.00 rad
    assert_eq!(r.nrc(ms(0), &adjust), 0x7F, "default session");
    r.ask(ms(1), &[0x10, 0x03]);
    assert_eq!(r.nrc(ms(2), &adjust), 0x33, "locked");
    r.unlock(ms(3));
    assert_eq!(r.nrc(ms(4), &[0x2F, 0x01, 0x24]), 0x13);
    assert_eq!(
        r.nrc(ms(4), &[0x2F, 0x01, 0x10, 0x03, 0x00, 0x00]),
        0x31,
        "EngineSpeed: no control"
    );
    assert_eq!(
        r.nrc(ms(4), &[0x2F, 0x01, 0x24, 0x02]),
        0x31,
        "freezeCurrentState"
    );
    assert_eq!(r.nrc(ms(4), &[0x2F, 0x01, 0x24, 0x03, 0x03]), 0x13);
    assert_eq!(r.nrc(ms(4), &[0x2F, 0x01, 0x24, 0x00, 0x00]), 0x13);
    assert_eq!(
        r.nrc(ms(4), &[0x2F, 0x01, 0x24, 0x03, 0x0E, 0x11]),
        0x31,
        "36.01 rad"
    );
    assert_eq!(
        r.nrc(ms(4), &[0x2F, 0x01, 0x24, 0x03, 0xFF, 0xFF]),
        0x31,
        "-0.01 rad"
    );
    r.ecu.io_refused = true;
    assert_eq!(r.nrc(ms(5), &adjust), 0x22);
    r.ecu.io_refused = false;
    assert_eq!(
        r.ask(ms(6), &adjust),
        Some(vec![0x6F, 0x01, 0x24, 0x03, 0x03, 0xE8])
    );
    assert_eq!(r.ecu.io, Some(10.0));
    assert_eq!(
        r.ask(ms(7), &[0x2F, 0x01, 0x24, 0x03, 0x0E, 0x10]),
        Some(vec![0x6F, 0x01, 0x24, 0x03, 0x0E, 0x10])
    );
    assert_eq!(r.ecu.io, Some(36.0));
    assert_eq!(
        r.ask(ms(8), &[0x2F, 0x01, 0x24, 0x00]),
        Some(vec![0x6F, 0x01, 0x24, 0x00, 0x00, 0x19])
    );
    assert_eq!(r.ecu.io, None);
}

/// 0x31 on LearnKissPoints (RID 0201): the checks in order, the pending start (NRC
/// 0x78 at once and every half P2*, S3 held meanwhile), and the final response with
/// the status record (status byte, then both kiss points x 0.01 rad).
#[test]
fn routine_control_starts_pends_and_answers_when_the_routine_ends() {
    let mut r = Rig::new();
    let start = [0x31, 0x01, 0x02, 0x01];
    let results = [0x31, 0x03, 0x02, 0x01];
    assert_eq!(r.nrc(ms(0), &start), 0x7F, "default session");
    r.ask(ms(1), &[0x10, 0x03]);
    assert_eq!(r.nrc(ms(2), &start), 0x33, "locked");
    r.unlock(ms(3));
    assert_eq!(r.nrc(ms(4), &[0x31, 0x04, 0x02, 0x01]), 0x12);
    assert_eq!(r.nrc(ms(4), &[0x31, 0x01, 0x02]), 0x13);
    assert_eq!(r.nrc(ms(4), &[0x31, 0x01, 0x12, 0x34]), 0x31, "no such RID");
    assert_eq!(
        r.nrc(ms(4), &[0x31, 0x01, 0x02, 0x01, 0x00]),
        0x13,
        "options"
    );
    assert_eq!(r.nrc(ms(4), &results), 0x24, "results before a start");
    assert_eq!(
        r.nrc(ms(4), &[0x31, 0x02, 0x02, 0x01]),
        0x24,
        "stop, not running"
    );
    r.ecu.routine_refused = true;
    assert_eq!(r.nrc(ms(5), &start), 0x22);
    r.ecu.routine_refused = false;
    assert!(!r.server.response_pending());

    // The suppressPosRspMsgIndicationBit does not suppress a pending start's answers.
    assert_eq!(
        r.ask(ms(10), &[0x31, 0x81, 0x02, 0x01]),
        Some(vec![0x7F, 0x31, 0x78])
    );
    assert!(r.server.response_pending());
    assert_eq!(r.server.poll_timeout(), Some(ms(2510)));
    assert_eq!(r.server.poll_response(ms(2509), &r.ecu), None);
    assert_eq!(
        r.server.poll_response(ms(2510), &r.ecu),
        Some(vec![0x7F, 0x31, 0x78])
    );
    assert_eq!(
        r.server.poll_response(ms(5010), &r.ecu),
        Some(vec![0x7F, 0x31, 0x78])
    );
    // No S3 fallback while the answer is pending.
    r.server.handle_timeout(ms(7000));
    assert_eq!(r.server.session(), 0x03);
    assert_eq!(r.nrc(ms(7000), &start), 0x24, "started twice");
    assert_eq!(
        r.ask(ms(7001), &results),
        Some(vec![0x71, 0x03, 0x02, 0x01, 0x01, 0x03, 0x5D, 0x03, 0x87])
    );
    r.ecu.routine = Some(RoutineState::Completed);
    assert_eq!(
        r.server.poll_response(ms(9000), &r.ecu),
        Some(vec![0x71, 0x01, 0x02, 0x01, 0x00, 0x03, 0x5D, 0x03, 0x87])
    );
    assert!(!r.server.response_pending());
    // S3 runs again from the final response.
    r.server.handle_timeout(ms(13999));
    assert_eq!(r.server.session(), 0x03);
    assert_eq!(
        r.ask(ms(13999), &results),
        Some(vec![0x71, 0x03, 0x02, 0x01, 0x00, 0x03, 0x5D, 0x03, 0x87])
    );

    // A run whose conditions end: its start is answered 0x22, its results say so.
    assert_eq!(r.ask(ms(14000), &start), Some(vec![0x7F, 0x31, 0x78]));
    r.ecu.routine = Some(RoutineState::Aborted);
    assert_eq!(
        r.server.poll_response(ms(14010), &r.ecu),
        Some(vec![0x7F, 0x31, 0x22])
    );
    assert_eq!(r.ask(ms(14020), &results).map(|v| v[4]), Some(0x04));
    // A stopped one: both the stop and the start are answered with status 02.
    assert_eq!(r.ask(ms(14030), &start), Some(vec![0x7F, 0x31, 0x78]));
    assert_eq!(
        r.ask(ms(14040), &[0x31, 0x02, 0x02, 0x01]),
        Some(vec![0x71, 0x02, 0x02, 0x01, 0x02, 0x03, 0x5D, 0x03, 0x87])
    );
    assert_eq!(
        r.server
            .poll_response(ms(14050), &r.ecu)
            .map(|v| v[..5].to_vec()),
        Some(vec![0x71, 0x01, 0x02, 0x01, 0x02])
    );
    // A reset drops a pending answer.
    assert_eq!(r.ask(ms(14060), &start), Some(vec![0x7F, 0x31, 0x78]));
    assert!(!r.server.restarted().response_pending());
}
