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

/// What the closed-loop diagnostic tests sample of the plant every 10 ms.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    pub t: f64,
    /// Gears engaged on the odd and the even shaft (0 none).
    pub engaged: [u8; 2],
    /// Each clutch's normal force [N].
    pub force_n: [f64; 2],
    /// Each actuator's motor angle [rad].
    pub angle_rad: [f64; 2],
    pub vehicle_mps: f64,
    pub engine_rpm: f64,
    /// Each clutch's torque [Nm], engine into gearbox positive, and whether it is
    /// locked.
    pub clutch_torque_nm: [f64; 2],
    pub locked: [bool; 2],
    pub engine_torque_nm: f64,
}

/// The driver's `steps` (from, selector raw, throttle %), the TCU with the paper's
/// force-aided calibration, `plant` and a tester sending `plan`, in lockstep until
/// `end`.
pub fn run_paper(
    plant: &mut dct_plant::force_aided::PaperPlant,
    steps: Vec<(Duration, u8, f64)>,
    plan: Vec<(Duration, Req)>,
    end: Duration,
) -> (dct_tcu::Tcu, Tester, Vec<Sample>) {
    let cal = dct_sim::paper::paper_calibration(dct_actuator::Variant::ForceAided);
    run_paper_with(dct_tcu::Tcu::new(cal), plant, steps, plan, end)
}

/// [`run_paper`] with `tcu` as it is (a restored non-volatile memory, say).
pub fn run_paper_with(
    mut tcu: dct_tcu::Tcu,
    plant: &mut dct_plant::force_aided::PaperPlant,
    steps: Vec<(Duration, u8, f64)>,
    plan: Vec<(Duration, Req)>,
    end: Duration,
) -> (dct_tcu::Tcu, Tester, Vec<Sample>) {
    let mut plan = plan;
    plan.sort_by_key(|(t, _)| *t);
    let script = dct_sim::DriverScript {
        steps: steps
            .into_iter()
            .map(|(t, s, th)| (t, s, th, 0.0))
            .collect(),
        paddles: vec![],
    };
    let mut driver = dct_sim::ScriptedDriver::new(script);
    let mut tester = Tester::new(plan);
    let mut ls = dct_io::run::Lockstep::new(4);
    let mut samples = Vec::new();
    let mut now = Duration::ZERO;
    while now < end {
        now += Duration::from_millis(10);
        ls.run_until(
            &mut [&mut driver, &mut tcu, &mut *plant, &mut tester],
            now,
            |_: Timestamp, _: &Frame| {},
        )
        .expect("in-process bus");
        plant.handle_timeout(now);
        let d = plant.driveline();
        let act = |k: usize| &plant.actuator_model(k).expect("paper actuator").inner;
        samples.push(Sample {
            t: now.as_secs_f64(),
            engaged: d.engaged,
            force_n: [0, 1].map(|k| act(k).normal_force_n()),
            angle_rad: [0, 1].map(|k| act(k).motor_angle_rad()),
            vehicle_mps: plant.driveline_model().vehicle_speed_mps(),
            engine_rpm: d.engine_rpm,
            clutch_torque_nm: d.clutch_torque_nm,
            locked: d.locked,
            engine_torque_nm: d.engine_torque_nm,
        });
    }
    (tcu, tester, samples)
}

/// Judged from the plant: the car never moved, and no clutch was pressed on a shaft
/// with a gear in.
pub fn assert_car_held(samples: &[Sample]) {
    for x in samples {
        assert!(x.vehicle_mps.abs() < 0.01, "the car moved: {x:?}");
        for k in 0..2 {
            if x.engaged[k] != 0 {
                assert!(
                    x.force_n[k] < 1.0,
                    "clutch {} pressed in gear: {x:?}",
                    k + 1
                );
            }
        }
    }
}

/// The requests that enter the extended session and unlock at 1.00-1.02 s.
pub fn unlock_at_1s() -> Vec<(Duration, Req)> {
    let ms = Duration::from_millis;
    vec![
        (ms(1000), Req::Raw(vec![0x10, 0x03])),
        (ms(1010), Req::Raw(vec![0x27, 0x01])),
        (ms(1020), Req::KeyForLastSeed),
    ]
}

/// Every answer to `sid` (positive or NRC) from `from` on.
pub fn answers_to(t: &Tester, sid: u8, from: Duration) -> Vec<(Duration, Vec<u8>)> {
    t.got
        .iter()
        .filter(|(at, r)| *at >= from && (r[0] == sid + 0x40 || r[..2] == [0x7F, sid]))
        .cloned()
        .collect()
}
