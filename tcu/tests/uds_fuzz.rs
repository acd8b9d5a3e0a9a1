//! 100 000 random diagnostic requests at a running TCU core, over ISO-TP frames in
//! virtual time: random lengths up to 4095 bytes, random SIDs (half of them ones the
//! description lists) and sub-functions, truncated multi-frame transfers and stray
//! functional frames. The server never panics; every physically addressed request
//! gets a well-formed positive response, an NRC, or a suppression the standard
//! allows; and the TCU's cyclic frames keep their timing meanwhile.
//!
//! ECUReset (0x11) and CommunicationControl (0x28) are left out of the random SIDs:
//! they silence the cyclic frames on purpose (tests/test_uds.py checks that).
use dct_core::{Frame, Node};
use dct_dbc::{DiagFunctionalReq, DiagTcuPhysReq, DiagTcuPhysResp, TcuClutchCmd};
use dct_tcu::Tcu;
use std::time::Duration;

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

struct Bench {
    tcu: Tcu,
    tester: isotp::Channel,
    now: Duration,
    clutch_cmd: Vec<Duration>,
}

impl Bench {
    /// Frames both ways at `now` until neither side has more; the tester's messages.
    fn exchange(&mut self) -> Vec<Vec<u8>> {
        let mut got = Vec::new();
        let mut moved = true;
        while moved {
            moved = false;
            while let Some(f) = self.tester.poll_transmit(self.now) {
                let frame = Frame::standard(DiagTcuPhysReq::RAW_ID, f.data()).expect("8 bytes");
                self.tcu.handle_frame(self.now, &frame);
                moved = true;
            }
            while let Some(f) = self.tcu.poll_transmit() {
                match f.standard_id() {
                    Some(id) if id == DiagTcuPhysResp::RAW_ID => {
                        self.tester
                            .handle_frame(self.now, embedded_can::Frame::data(&f));
                        moved = true;
                    }
                    Some(id) if id == TcuClutchCmd::RAW_ID => self.clutch_cmd.push(self.now),
                    _ => {}
                }
            }
        }
        while let Some(ev) = self.tester.poll_event() {
            if let isotp::Event::Received(m) = ev {
                got.push(m);
            }
        }
        got
    }

    fn step(&mut self) {
        self.now += Duration::from_millis(1);
        self.tester.handle_timeout(self.now);
        if self.tcu.poll_timeout().is_some_and(|t| t <= self.now) {
            self.tcu.handle_timeout(self.now);
        }
    }
}

fn random_request(rng: &mut Rng) -> Vec<u8> {
    const LISTED: [u8; 7] = [0x10, 0x3E, 0x22, 0x27, 0x19, 0x14, 0x85];
    let len = match rng.below(8) {
        0 => 1 + rng.below(4095) as usize,
        1 => 8 + rng.below(56) as usize,
        _ => 1 + rng.below(7) as usize,
    };
    let mut req: Vec<u8> = (0..len).map(|_| rng.next() as u8).collect();
    if rng.below(2) == 0 {
        req[0] = LISTED[rng.below(LISTED.len() as u64) as usize];
    }
    if matches!(req[0], 0x11 | 0x28) {
        req[0] = 0x31;
    }
    req
}

fn well_formed(req: &[u8], resp: Option<&Vec<u8>>) -> bool {
    const SPRMIB: [u8; 6] = [0x10, 0x3E, 0x27, 0x11, 0x28, 0x85];
    match resp.map(Vec::as_slice) {
        None => SPRMIB.contains(&req[0]) && req.get(1).is_some_and(|b| b & 0x80 != 0),
        Some([0x7F, sid, _code]) => *sid == req[0],
        Some(r) => r[0] == req[0].wrapping_add(0x40),
    }
}

#[test]
fn random_requests_get_well_formed_answers_and_the_cyclic_frames_keep_their_period() {
    let mut rng = Rng(0x5EED_D1A6_0000_0013);
    let mut b = Bench {
        tcu: Tcu::default(),
        tester: isotp::Channel::new(isotp::Config {
            tx_id: u32::from(DiagTcuPhysReq::RAW_ID),
            rx_id: u32::from(DiagTcuPhysResp::RAW_ID),
            ..isotp::Config::default()
        }),
        now: Duration::ZERO,
        clutch_cmd: Vec::new(),
    };
    let (mut answered, mut suppressed, mut truncated, mut functional) = (0u32, 0u32, 0u32, 0u32);
    for _ in 0..100_000 {
        // Now and then a first frame that never gets its consecutive frames, or a
        // random functional frame; the next request aborts or ignores them.
        match rng.below(40) {
            0 => {
                let len = 8 + rng.below(4088) as u16;
                let mut data = [0u8; 8];
                data[0] = 0x10 | (len >> 8) as u8;
                data[1] = len as u8;
                let frame = Frame::standard(DiagTcuPhysReq::RAW_ID, &data).expect("8 bytes");
                b.tcu.handle_frame(b.now, &frame);
                truncated += 1;
            }
            1 => {
                let data: Vec<u8> = (0..1 + rng.below(8)).map(|_| rng.next() as u8).collect();
                if !data.get(1).is_some_and(|s| matches!(s, 0x11 | 0x28)) {
                    let frame =
                        Frame::standard(DiagFunctionalReq::RAW_ID, &data).expect("<= 8 bytes");
                    b.tcu.handle_frame(b.now, &frame);
                    functional += 1;
                }
            }
            _ => {}
        }
        // A functional answer to the stray frame is not this request's.
        b.exchange();
        let req = random_request(&mut rng);
        b.tester.send(b.now, &req).expect("at most 4095 bytes");
        let start = b.now;
        let mut resp = None;
        while resp.is_none() && b.now < start + Duration::from_millis(100) {
            resp = b.exchange().pop();
            if resp.is_none() {
                b.step();
            }
        }
        assert!(
            well_formed(&req, resp.as_ref()),
            "{:02X?} -> {resp:02X?}",
            &req[..req.len().min(8)]
        );
        if resp.is_some() {
            answered += 1;
        } else {
            suppressed += 1;
        }
        b.step();
    }
    let gaps: Vec<Duration> = b.clutch_cmd.windows(2).map(|w| w[1] - w[0]).collect();
    let mut sorted = gaps.clone();
    sorted.sort();
    let median = sorted[sorted.len() / 2];
    let largest = *sorted.last().expect("frames");
    println!(
        "{answered} answered, {suppressed} suppressed, {truncated} truncated transfers, {functional} \
         functional frames; {} s simulated; TCU_ClutchCmd median {median:?}, largest gap {largest:?}",
        b.now.as_secs()
    );
    assert_eq!(answered + suppressed, 100_000);
    let cycle = Duration::from_millis(10);
    assert!(median.abs_diff(cycle) <= cycle / 100, "median {median:?}");
    assert!(largest <= 2 * cycle, "largest gap {largest:?}");
}
