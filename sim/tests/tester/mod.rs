//! A UDS tester as one more node on the lockstep bus, speaking ISO-TP (crate
//! isotp) to the TCU's diagnostic IDs: the closed-loop diagnostic tests share it.
use dct_core::{Frame, Node, Timestamp};
use dct_dbc::{DiagTcuPhysReq, DiagTcuPhysResp};
use dct_uds::Description;
use std::collections::VecDeque;
use std::time::Duration;

/// What the tester sends: bytes, or SecurityAccess's key for the last seed it got.
pub enum Req {
    Raw(Vec<u8>),
    KeyForLastSeed,
}

/// A tester that sends each request at its instant and keeps every response.
pub struct Tester {
    chan: isotp::Channel,
    plan: VecDeque<(Duration, Req)>,
    pub got: Vec<(Duration, Vec<u8>)>,
    tx: VecDeque<Frame>,
}

impl Tester {
    pub fn new(plan: Vec<(Duration, Req)>) -> Tester {
        Tester {
            chan: isotp::Channel::new(isotp::Config {
                tx_id: u32::from(DiagTcuPhysReq::RAW_ID),
                rx_id: u32::from(DiagTcuPhysResp::RAW_ID),
                ..isotp::Config::default()
            }),
            plan: plan.into(),
            got: Vec::new(),
            tx: VecDeque::new(),
        }
    }

    fn key(&self) -> Vec<u8> {
        let seed = self
            .got
            .iter()
            .rev()
            .find(|(_, r)| r.len() == 6 && r[..2] == [0x67, 0x01])
            .map(|(_, r)| u32::from_be_bytes([r[2], r[3], r[4], r[5]]))
            .expect("a seed before the key");
        let key = Description::tcu()
            .security_level(1)
            .expect("level 1")
            .key(seed);
        let mut v = vec![0x27, 0x02];
        v.extend(key.to_be_bytes());
        v
    }

    fn pump(&mut self, now: Timestamp) {
        while let Some(f) = self.chan.poll_transmit(now) {
            self.tx
                .push_back(Frame::standard(DiagTcuPhysReq::RAW_ID, f.data()).expect("8 bytes"));
        }
        while let Some(ev) = self.chan.poll_event() {
            if let isotp::Event::Received(r) = ev {
                self.got.push((now, r));
            }
        }
    }

    /// The response to the request sent at `at` whose first byte is `sid + 0x40` or
    /// that is its NRC.
    pub fn answer(&self, at: Duration, sid: u8) -> &[u8] {
        self.got
            .iter()
            .find(|(t, r)| *t >= at && (r[0] == sid + 0x40 || r[..2] == [0x7F, sid]))
            .map(|(_, r)| r.as_slice())
            .unwrap_or_else(|| panic!("no answer to 0x{sid:02X} sent at {at:?}"))
    }
}

impl Node for Tester {
    fn handle_frame(&mut self, now: Timestamp, frame: &Frame) {
        if frame.standard_id() == Some(DiagTcuPhysResp::RAW_ID) {
            self.chan
                .handle_frame(now, embedded_can::Frame::data(frame));
            self.pump(now);
        }
    }
    fn handle_timeout(&mut self, now: Timestamp) {
        self.chan.handle_timeout(now);
        while self.plan.front().is_some_and(|(t, _)| *t <= now) {
            let Some((_, req)) = self.plan.pop_front() else {
                break;
            };
            let bytes = match req {
                Req::Raw(b) => b,
                Req::KeyForLastSeed => self.key(),
            };
            self.chan
                .send(now, &bytes)
                .expect("a request ISO-TP carries");
        }
        self.pump(now);
    }
    fn poll_transmit(&mut self) -> Option<Frame> {
        self.tx.pop_front()
    }
    fn poll_timeout(&self) -> Option<Timestamp> {
        let next = self.plan.front().map(|(t, _)| *t);
        next.into_iter().chain(self.chan.poll_timeout()).min()
    }
}
