//! Diagnostics: the UDS server (crate dct-uds) on the DBC's DIAG_* frames, through
//! the sans-IO ISO-TP transport (crate isotp), serving the TCU's live state.
//!
//! Physical requests arrive on `DIAG_TcuPhysReq` (0x7E1) as ISO-TP messages of any
//! length; functional ones on `DIAG_FunctionalReq` (0x7DF) as single frames only
//! (ISO 15765-2 allows nothing else there). Every response and flow control goes on
//! `DIAG_TcuPhysResp` (0x7E9), padded with 0xCC.
use crate::dtc::{DtcMemory, DtcRecord};
use crate::routines::{Routines, LEARN_KISS};
use crate::strategy::{ClutchCmd, Inputs, Outputs, Selector, Strategy};
use dct_core::{Frame, Timestamp};
use dct_dbc::{DiagFunctionalReq, DiagTcuPhysReq, DiagTcuPhysResp, RxStats};
use dct_uds::{Addressing, Application, Description, RoutineState, Server, Value};
use isotp::pdu::Pdu;
use std::collections::VecDeque;

/// What the TCU says about itself (F190, F18C, F195).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Identity {
    pub vin: String,
    pub serial: String,
    pub software_version: String,
}

impl Default for Identity {
    fn default() -> Self {
        Identity {
            // 17 characters without I, O and Q, as a VIN has.
            vin: "DCT0EMU0000000001".into(),
            serial: "TCU0000001".into(),
            software_version: env!("CARGO_PKG_VERSION").into(),
        }
    }
}

/// Calibration values a tester wrote (0x2E), persisted with the identity: `None`
/// for what the calibration keeps.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Written {
    /// KissPointAngle [rad].
    pub kiss_angle_rad: Option<f64>,
    /// TorquePhaseTime [ms].
    pub torque_phase_ms: Option<f64>,
    /// InertiaPhaseTime [ms].
    pub inertia_phase_ms: Option<f64>,
}

impl Written {
    /// The field of the numeric DID `did`, if it is a written calibration value.
    fn field(&mut self, did: &str) -> Option<&mut Option<f64>> {
        match did {
            "KissPointAngle" => Some(&mut self.kiss_angle_rad),
            "TorquePhaseTime" => Some(&mut self.torque_phase_ms),
            "InertiaPhaseTime" => Some(&mut self.inertia_phase_ms),
            _ => None,
        }
    }
}

/// SecurityAccess seeds come from this and each request's instant: the same
/// requests at the same instants give the same seeds (lockstep), while a tester in
/// real time cannot predict them to the microsecond. Not cryptographic.
const SEED: u64 = 0xD1A6_5EED_0000_0001;

/// The TCU's diagnostic port.
pub struct Diagnostics {
    phys: isotp::Channel,
    server: Server,
    identity: Identity,
    /// Counts writes of what is persisted (the identity).
    generation: u64,
    /// A tester's motor angle [rad] for each clutch's actuator (0x2F), while it has
    /// control.
    io: [Option<f64>; 2],
    /// The kiss point [rad] a tester wrote (0x2E), persisted with the identity.
    written: Written,
    /// The routines (0x31): their last runs, what they learned.
    routines: Routines,
    /// `Some`: physical requests and their responses are whole messages, carried by
    /// an ISO-TP outside the core (the Linux kernel's on SocketCAN); these are the
    /// responses not yet handed out. `None`: the core's own ISO-TP on raw frames.
    messages: Option<VecDeque<Vec<u8>>>,
}

impl Default for Diagnostics {
    fn default() -> Self {
        Diagnostics {
            phys: isotp::Channel::new(isotp::Config {
                tx_id: u32::from(DiagTcuPhysResp::RAW_ID),
                rx_id: u32::from(DiagTcuPhysReq::RAW_ID),
                ..isotp::Config::default()
            }),
            server: Server::new(Description::tcu(), SEED),
            identity: Identity::default(),
            generation: 0,
            io: [None; 2],
            written: Written::default(),
            routines: Routines::default(),
            messages: None,
        }
    }
}

/// The TCU state a request may read or change.
pub(crate) struct Live<'a> {
    pub inputs: &'a Inputs,
    pub strategy: &'a Strategy,
    pub dtc: &'a mut DtcMemory,
    pub rx: &'a RxStats,
    pub timeouts: u64,
    /// What the standing-still conditions read can be trusted: both shafts report
    /// gears the TCU's commands explain (GearImplausible not failing), and the lever
    /// reports a position (not SNA, which reads as N).
    pub io_trusted: bool,
    /// The clutch commands of the last TCU_ClutchCmd (a tester's adjustment or a
    /// routine included), which the ClutchNForceTarget DIDs read.
    pub clutch_sent: [ClutchCmd; 2],
}

impl Diagnostics {
    /// True for the IDs this port takes (before any DBC decoding: ISO-TP frames
    /// may be shorter than the DBC's 8 bytes).
    pub fn takes(id: u16) -> bool {
        id == DiagTcuPhysReq::RAW_ID || id == DiagFunctionalReq::RAW_ID
    }

    pub fn server(&self) -> &Server {
        &self.server
    }

    pub fn identity(&self) -> &Identity {
        &self.identity
    }

    /// Writes of the persisted identity so far.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    pub(crate) fn set_vin(&mut self, vin: String) {
        self.identity.vin = vin;
        self.generation += 1;
    }

    pub(crate) fn take_reset(&mut self) -> Option<dct_uds::Reset> {
        self.server.take_reset()
    }

    pub(crate) fn hard_reset_silence(&self) -> std::time::Duration {
        self.server.description().hard_reset_silence
    }

    /// The port after an ECU reset: a fresh ISO-TP channel (the reset's response is
    /// a single frame, already handed out), the server restarted (see
    /// [`Server::restarted`]).
    pub(crate) fn restarted(&self) -> Diagnostics {
        Diagnostics {
            phys: isotp::Channel::new(self.phys.config().clone()),
            server: self.server.restarted(),
            identity: self.identity.clone(),
            generation: self.generation,
            // A reset ends every adjustment.
            io: [None; 2],
            written: self.written,
            // And every routine; what one learned stays.
            routines: self.routines.restarted(),
            // Responses not handed out yet (the reset's own) still go.
            messages: self.messages.clone(),
        }
    }

    /// From now on physical requests and responses are whole messages
    /// ([`Diagnostics::handle_message`], [`Diagnostics::poll_message`]); raw frames on
    /// the physical IDs belong to the outside ISO-TP and are not taken.
    pub(crate) fn use_outside_isotp(&mut self) {
        self.messages.get_or_insert_with(VecDeque::new);
    }

    pub fn outside_isotp(&self) -> bool {
        self.messages.is_some()
    }

    /// A physically addressed request, whole, from the outside ISO-TP.
    pub(crate) fn handle_message(&mut self, now: Timestamp, req: &[u8], live: &mut Live<'_>) {
        self.serve(now, req, Addressing::Physical, live);
    }

    /// The next response for the outside ISO-TP to send.
    pub(crate) fn poll_message(&mut self) -> Option<Vec<u8>> {
        self.messages.as_mut().and_then(VecDeque::pop_front)
    }

    /// The kiss point a tester wrote, if any.
    pub fn kiss_angle(&self) -> Option<f64> {
        self.written.kiss_angle_rad
    }

    /// Every calibration value a tester wrote.
    pub fn written(&self) -> Written {
        self.written
    }

    /// Calibration values read back from the non-volatile memory.
    pub(crate) fn set_written(&mut self, written: Written) {
        self.written = written;
        self.generation += 1;
    }

    /// Each clutch's learned kiss point, if any (0x31 LearnKissPoints).
    pub fn learned_kiss(&self) -> [Option<f64>; 2] {
        self.routines.learned_kiss_rad
    }

    pub(crate) fn set_learned_kiss(&mut self, rad: [Option<f64>; 2]) {
        self.routines.learned_kiss_rad = rad;
        self.generation += 1;
    }

    /// The verdict of a self-test (0x31 ActuatorSelfTest) that completed since the
    /// last call: both actuators passed.
    pub(crate) fn take_self_test_verdict(&mut self) -> Option<bool> {
        self.routines.verdict.take()
    }

    /// The motor angles [rad] a tester controls (0x2F), after ending the control the
    /// conditions no longer allow (`io_conditions`, and `trusted`: see
    /// [`Live::io_trusted`]), and the control of a DID whose session or security level
    /// is no longer the server's (a session change, or 10 03 again, which locks);
    /// while a routine runs (0x31), the angles it asks for at `now` (see
    /// [`crate::kiss_learn::KissLearn::step`], [`crate::self_test::SelfTest::step`]).
    pub(crate) fn io_control(
        &mut self,
        now: Timestamp,
        i: &Inputs,
        stopped_kmh: f64,
        trusted: bool,
    ) -> [Option<f64>; 2] {
        let server = &self.server;
        let holds = |name: &str| {
            trusted
                && move_conditions(i, stopped_kmh)
                && (server.description().routines.iter())
                    .find(|r| r.name == name)
                    .is_some_and(|r| server.may_run(r))
        };
        if let Some((cmd, learned)) = self.routines.step(now, i, holds) {
            if learned {
                self.generation += 1;
            }
            if self.routines.running() {
                return cmd;
            }
        }
        for (k, name) in IO_DIDS.iter().enumerate() {
            let desc = self.server.description();
            let still = desc
                .did_named(name)
                .is_some_and(|d| self.server.may_control(d));
            if !still || !trusted || !move_conditions(i, stopped_kmh) {
                self.io[k] = None;
            }
        }
        self.io
    }

    pub(crate) fn handle_frame(
        &mut self,
        now: Timestamp,
        id: u16,
        data: &[u8],
        live: &mut Live<'_>,
        tx: &mut impl Extend<Frame>,
    ) {
        if id == DiagTcuPhysReq::RAW_ID {
            if self.messages.is_some() {
                return; // the outside ISO-TP's frames
            }
            self.phys.handle_frame(now, data);
        } else if let Ok(Pdu::Single(req)) = Pdu::decode(data) {
            let req = req.to_vec();
            self.serve(now, &req, Addressing::Functional, live);
            self.drain(now, tx);
            return;
        }
        self.pump(now, live, tx);
    }

    pub(crate) fn handle_timeout(
        &mut self,
        now: Timestamp,
        live: &mut Live<'_>,
        tx: &mut impl Extend<Frame>,
    ) {
        self.phys.handle_timeout(now);
        self.server.handle_timeout(now);
        self.pump(now, live, tx);
    }

    pub fn poll_timeout(&self) -> Option<Timestamp> {
        [self.phys.poll_timeout(), self.server.poll_timeout()]
            .into_iter()
            .flatten()
            .min()
    }

    /// Serves every message the channel received and a pending response due, then
    /// hands out its frames.
    pub(crate) fn pump(
        &mut self,
        now: Timestamp,
        live: &mut Live<'_>,
        tx: &mut impl Extend<Frame>,
    ) {
        while let Some(ev) = self.phys.poll_event() {
            if let isotp::Event::Received(req) = ev {
                self.serve(now, &req, Addressing::Physical, live);
            }
        }
        if self.server.response_pending() {
            let (server, app) = self.split(now, live);
            // Queued behind what is still going out (a stopRoutine's own answer first).
            if let Some(resp) = server.poll_response(now, &app) {
                self.send(now, resp);
            }
        }
        self.drain(now, tx);
    }

    fn drain(&mut self, now: Timestamp, tx: &mut impl Extend<Frame>) {
        while let Some(f) = self.phys.poll_transmit(now) {
            tx.extend(Frame::standard(DiagTcuPhysResp::RAW_ID, f.data()));
        }
    }

    /// The server and what it may read and change, borrowed apart.
    fn split<'s, 'a>(
        &'s mut self,
        now: Timestamp,
        live: &'s mut Live<'a>,
    ) -> (&'s mut Server, App<'a, 's>) {
        let app = App {
            live,
            identity: &mut self.identity,
            generation: &mut self.generation,
            io: &mut self.io,
            written: &mut self.written,
            routines: &mut self.routines,
            now,
        };
        (&mut self.server, app)
    }

    fn serve(&mut self, now: Timestamp, req: &[u8], addressing: Addressing, live: &mut Live<'_>) {
        let (server, mut app) = self.split(now, live);
        if let Some(resp) = server.handle_request(now, req, addressing, &mut app) {
            // A new request while the last response is still going out (its tester
            // sends no flow control): the tester gave up on that one, so it is
            // aborted and this response goes now (an ECUReset's must precede the reset).
            if self.phys.is_sending() {
                self.phys = isotp::Channel::new(self.phys.config().clone());
            }
            self.send(now, resp);
        }
    }

    /// A response onto the ISO-TP in use.
    fn send(&mut self, now: Timestamp, resp: Vec<u8>) {
        match &mut self.messages {
            Some(out) => out.push_back(resp),
            // The server keeps responses within ISO-TP's 4095 bytes (else NRC 0x14).
            None => {
                let _ = self.phys.send(now, &resp);
            }
        }
    }
}

struct App<'a, 'b> {
    live: &'b mut Live<'a>,
    identity: &'b mut Identity,
    generation: &'b mut u64,
    io: &'b mut [Option<f64>; 2],
    written: &'b mut Written,
    routines: &'b mut Routines,
    now: Timestamp,
}

/// When a tester may change what the clutches do (0x2F, the kiss point by 0x2E):
/// selector P or N, standing, plant frames arriving.
fn io_conditions(i: &Inputs, stopped_kmh: f64) -> bool {
    matches!(i.selector, Selector::P | Selector::N)
        && i.vehicle_kmh.abs() < stopped_kmh
        && i.plant_ok
}

/// When a tester may move a clutch (0x2F): as [`io_conditions`], with the driver's
/// frames arriving (a lost lever keeps its last position, and a move to D would go
/// unseen).
fn move_conditions(i: &Inputs, stopped_kmh: f64) -> bool {
    io_conditions(i, stopped_kmh) && i.driver_ok
}

/// The DIDs 0x2F controls, one per clutch's actuator.
const IO_DIDS: [&str; 2] = ["Motor1Angle", "Motor2Angle"];

fn force_target(cmd: ClutchCmd) -> f64 {
    match cmd {
        ClutchCmd::Force(f) => f,
        ClutchCmd::Open | ClutchCmd::Position(_) => 0.0,
    }
}

impl Application for App<'_, '_> {
    fn value(&self, did: &str) -> Option<Value> {
        let i = self.live.inputs;
        let o: &Outputs = self.live.strategy.outputs();
        let n = |x: f64| Some(Value::Number(x));
        let t = |s: &str| Some(Value::Text(s.as_bytes().to_vec()));
        match did {
            "VIN" => t(&self.identity.vin),
            "EcuSerialNumber" => t(&self.identity.serial),
            "SoftwareVersion" => t(&self.identity.software_version),
            "GearActual" => n(f64::from(o.gear_actual)),
            "GearTarget" => n(f64::from(o.gear_target)),
            "ShiftPhase" => n(f64::from(o.phase.raw())),
            "GearRatio" => n(self.gear_ratio(o.gear_actual)),
            "EngineSpeed" => n(i.engine_rpm),
            "EngineTorque" => n(i.engine_torque_nm),
            "InputShaft1Speed" => n(i.input_rpm[0]),
            "InputShaft2Speed" => n(i.input_rpm[1]),
            "OutputShaftSpeed" => n(i.output_rpm),
            "VehicleSpeed" => n(i.vehicle_kmh),
            "Clutch1ForceTarget" => n(force_target(self.live.clutch_sent[0])),
            "Clutch2ForceTarget" => n(force_target(self.live.clutch_sent[1])),
            "Clutch1Force" => n(i.normal_force_n[0]),
            "Clutch2Force" => n(i.normal_force_n[1]),
            "Motor1Angle" => n(i.motor_angle_rad[0]),
            "Motor2Angle" => n(i.motor_angle_rad[1]),
            "Motor1Speed" => n(i.motor_speed_rad_s[0]),
            "Motor2Speed" => n(i.motor_speed_rad_s[1]),
            // What was written, at once (the strategy takes it after the request).
            "KissPointAngle" => n(self.kiss_written()),
            // What was written, at once, else the calibration's.
            "TorquePhaseTime" => n(self
                .written
                .torque_phase_ms
                .unwrap_or(self.live.strategy.calibration().torque_time.as_secs_f64() * 1e3)),
            "InertiaPhaseTime" => n(self
                .written
                .inertia_phase_ms
                .unwrap_or(self.live.strategy.calibration().inertia_time.as_secs_f64() * 1e3)),
            "Clutch1KissPoint" => n(self.learned()[0].unwrap_or(self.kiss_written())),
            "Clutch2KissPoint" => n(self.learned()[1].unwrap_or(self.kiss_written())),
            "E2eDroppedFrames" => n(self.live.rx.e2e_dropped as f64),
            "RxTimeouts" => n(self.live.timeouts as f64),
            "OperatingTime" => n(self.now.as_secs_f64()),
            _ => self.routines.self_test_value(did).map(Value::Number),
        }
    }

    fn dtc_status(&self, name: &str) -> u8 {
        self.record(name).map_or(0, |r| r.status)
    }

    fn write_value(&mut self, _now: Timestamp, did: &str, data: &[u8]) -> Result<(), u8> {
        match did {
            "VIN" if crate::nvm::valid_vin(data) => {
                self.identity.vin = String::from_utf8_lossy(data).into_owned();
                *self.generation += 1;
                Ok(())
            }
            _ => Err(dct_uds::nrc::REQUEST_OUT_OF_RANGE),
        }
    }

    fn write_number(&mut self, _now: Timestamp, did: &str, value: f64) -> Result<(), u8> {
        if self.written.field(did).is_none() {
            return Err(dct_uds::nrc::REQUEST_OUT_OF_RANGE);
        }
        // Not while a fill or a shift uses it: standing in P or N.
        let stopped = self.live.strategy.calibration().stopped_kmh;
        if !(self.live.io_trusted && io_conditions(self.live.inputs, stopped)) {
            return Err(dct_uds::nrc::CONDITIONS_NOT_CORRECT);
        }
        // Not while a learning run aims around the old one.
        if self.routines.state(LEARN_KISS) == RoutineState::Running {
            return Err(dct_uds::nrc::CONDITIONS_NOT_CORRECT);
        }
        if let Some(field) = self.written.field(did) {
            *field = Some(value);
        }
        if did == "KissPointAngle" {
            // A kiss point set by hand replaces what was learned.
            self.routines.learned_kiss_rad = [None; 2];
        }
        *self.generation += 1;
        Ok(())
    }

    fn io_control(&mut self, _now: Timestamp, did: &str, adjust: Option<f64>) -> Result<(), u8> {
        let Some(k) = IO_DIDS.iter().position(|d| *d == did) else {
            return Err(dct_uds::nrc::REQUEST_OUT_OF_RANGE);
        };
        let stopped = self.live.strategy.calibration().stopped_kmh;
        let may = self.live.io_trusted && move_conditions(self.live.inputs, stopped);
        if adjust.is_some() && (!may || self.routines.running()) {
            return Err(dct_uds::nrc::CONDITIONS_NOT_CORRECT);
        }
        self.io[k] = adjust;
        Ok(())
    }

    fn routine_start(&mut self, now: Timestamp, routine: &str) -> Result<(), u8> {
        let cal = self.live.strategy.calibration();
        let i = self.live.inputs;
        // As for a 0x2F adjustment, with no clutch already in a tester's hands (the
        // server checked the session and security level).
        let standing = self.live.io_trusted
            && move_conditions(i, cal.stopped_kmh)
            && self.io.iter().all(Option::is_none);
        self.routines
            .start(now, routine, i, standing, [cal.kiss(0), cal.kiss(1)])
    }

    fn routine_stop(&mut self, _now: Timestamp, routine: &str) -> Result<(), u8> {
        self.routines.stop(routine)
    }

    fn routine_state(&self, routine: &str) -> RoutineState {
        self.routines.state(routine)
    }

    fn routine_result(&self, routine: &str, did: &str) -> Option<Value> {
        self.routines.result(routine, did).map(Value::Number)
    }

    fn dtc_snapshot(&self, name: &str, did: &str) -> Option<Value> {
        let s = self.record(name)?.snapshot?;
        let x = match did {
            "VehicleSpeed" => s.vehicle_kmh,
            "GearActual" => f64::from(s.gear_actual),
            "ShiftPhase" => f64::from(s.phase),
            "OperatingTime" => s.at.as_secs_f64(),
            _ => return None,
        };
        Some(Value::Number(x))
    }

    fn dtc_extended_data(&self, name: &str, record: &str) -> Option<u32> {
        // Stored from the first failure until a clear or aging.
        let r = self.record(name).filter(|r| r.occurrences > 0)?;
        match record {
            "OccurrenceCounter" => Some(r.occurrences),
            "AgingCounter" => Some(u32::from(r.aging)),
            _ => None,
        }
    }

    fn clear_dtcs(&mut self, _now: Timestamp, name: Option<&str>) {
        // A code still failing fails again at its monitor's next test (with a
        // snapshot of then).
        match name {
            None => self.live.dtc.clear(None),
            Some(n) => {
                if let Some(code) = crate::dtc::named(n) {
                    self.live.dtc.clear(Some(u16::from(code)));
                }
            }
        }
    }
}

impl App<'_, '_> {
    /// The kiss point written by 0x2E (at once: the strategy takes it after the
    /// request), else the calibration's.
    fn kiss_written(&self) -> f64 {
        self.written
            .kiss_angle_rad
            .unwrap_or(self.live.strategy.calibration().kiss_angle_rad)
    }

    fn learned(&self) -> [Option<f64>; 2] {
        self.routines.learned_kiss_rad
    }

    /// The overall ratio of forward gear `gear` (the DBC's Gear1..Gear6), 0 for none
    /// and for reverse.
    fn gear_ratio(&self, gear: u8) -> f64 {
        let ratios = &self.live.strategy.calibration().overall_ratio;
        match gear {
            1..=6 => ratios.get(usize::from(gear) - 1).copied().unwrap_or(0.0),
            _ => 0.0,
        }
    }

    /// The record of the DTC the description names `name`.
    fn record(&self, name: &str) -> Option<&DtcRecord> {
        self.live.dtc.record(crate::dtc::named(name)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_described_did_snapshot_did_and_extended_record_is_served() {
        use crate::dtc::{Dtc, DtcMemory, Snapshot, Test};
        let d = Description::tcu();
        let mut dtc = DtcMemory::default();
        let t = Timestamp::from_millis(1500);
        let snap = Snapshot {
            vehicle_kmh: 42.0,
            gear_actual: 3,
            phase: 0,
            at: t,
        };
        dtc.report(Dtc::PlantStatusLost, Test::Failed(snap), t);
        let strategy = Strategy::new(crate::strategy::Calibration::default());
        let mut live = Live {
            inputs: &Inputs::default(),
            strategy: &strategy,
            dtc: &mut dtc,
            rx: &RxStats::default(),
            timeouts: 0,
            io_trusted: true,
            clutch_sent: [ClutchCmd::Open; 2],
        };
        let mut identity = Identity::default();
        let mut generation = 0;
        let mut io = [None; 2];
        let mut written = Written::default();
        let mut routines = Routines::default();
        let app = App {
            live: &mut live,
            identity: &mut identity,
            generation: &mut generation,
            io: &mut io,
            written: &mut written,
            routines: &mut routines,
            now: t,
        };
        for did in &d.dids {
            // F186 is the server's own.
            assert!(
                did.id == 0xF186 || app.value(&did.name).is_some(),
                "{} not served",
                did.name
            );
        }
        for name in &d.snapshot.dids {
            assert!(
                app.dtc_snapshot("PlantStatusLost", name).is_some(),
                "snapshot {name}"
            );
        }
        let speed = app.dtc_snapshot("PlantStatusLost", "VehicleSpeed");
        assert_eq!(speed, Some(Value::Number(42.0)));
        assert_eq!(app.dtc_snapshot("GearImplausible", "VehicleSpeed"), None);
        let ext = |name: &str| app.dtc_extended_data("PlantStatusLost", name);
        for e in &d.extended_data {
            assert!(ext(&e.name).is_some(), "{}", e.name);
        }
        assert_eq!(
            (ext("OccurrenceCounter"), ext("AgingCounter")),
            (Some(1), Some(0))
        );
    }

    #[test]
    fn every_described_dtc_is_a_code_of_the_dbc() {
        for d in &Description::tcu().dtcs {
            let code = crate::dtc::named(&d.name);
            let code = code.unwrap_or_else(|| panic!("{}: no DBC code", d.name));
            assert_eq!(u32::from(u16::from(code)) << 8, d.number, "{}", d.name);
        }
    }
}

#[cfg(test)]
mod over_frames {
    use crate::Tcu;
    use dct_core::{EventKind, Frame, Node};
    use dct_dbc::{DiagFunctionalReq, DiagTcuPhysReq, DiagTcuPhysResp};
    use std::time::Duration;

    /// Carries one request from a tester's ISO-TP channel to the TCU and the answer
    /// back, in virtual time; returns the response and when it was complete. The
    /// request goes to `to`; the flow control of a long answer goes to the physical
    /// request ID, as ISO 15765-4 has it after a functional request.
    fn ask(tcu: &mut Tcu, t0: Duration, to: u16, req: &[u8]) -> Option<(Vec<u8>, Duration)> {
        let mut tester = isotp::Channel::new(isotp::Config {
            tx_id: u32::from(to),
            rx_id: u32::from(DiagTcuPhysResp::RAW_ID),
            ..isotp::Config::default()
        });
        tester.send(t0, req).ok()?;
        let mut now = t0;
        let mut id = to;
        // Twice P2 (50 ms): an answer later than that is no answer.
        while now < t0 + Duration::from_millis(100) {
            // Frames both ways until neither side has more at this instant.
            let mut moved = true;
            while moved {
                moved = false;
                while let Some(f) = tester.poll_transmit(now) {
                    tcu.handle_frame(now, &Frame::standard(id, f.data())?);
                    id = DiagTcuPhysReq::RAW_ID;
                    moved = true;
                }
                while let Some(f) = tcu.poll_transmit() {
                    if f.standard_id() == Some(DiagTcuPhysResp::RAW_ID) {
                        tester.handle_frame(now, embedded_can::Frame::data(&f));
                        moved = true;
                    }
                }
            }
            while let Some(ev) = tester.poll_event() {
                if let isotp::Event::Received(resp) = ev {
                    return Some((resp, now));
                }
            }
            now += Duration::from_millis(1);
            tester.handle_timeout(now);
            tcu.handle_timeout(now);
        }
        None
    }

    #[test]
    fn a_tester_reads_the_vin_over_iso_tp_in_the_same_millisecond() {
        let mut tcu = Tcu::default();
        let t0 = Duration::from_millis(100);
        let (resp, at) = ask(
            &mut tcu,
            t0,
            DiagTcuPhysReq::RAW_ID,
            &[0x22, 0xF1, 0x90, 0xF1, 0x95],
        )
        .expect("answer");
        let mut want = vec![0x62, 0xF1, 0x90];
        want.extend_from_slice(b"DCT0EMU0000000001");
        want.extend_from_slice(&[0xF1, 0x95]);
        want.extend_from_slice(format!("{:<8}", env!("CARGO_PKG_VERSION")).as_bytes());
        assert_eq!(resp, want);
        // FF, FC and all CFs (STmin 0) within the step the request arrived in.
        assert_eq!(at, t0);
    }

    #[test]
    fn functional_requests_are_answered_physically_and_unsupported_ones_stay_silent() {
        let mut tcu = Tcu::default();
        let t = Duration::from_millis(5);
        let (resp, _) = ask(&mut tcu, t, DiagFunctionalReq::RAW_ID, &[0x3E, 0x00]).expect("3E");
        assert_eq!(resp, vec![0x7E, 0x00]);
        assert_eq!(
            ask(
                &mut tcu,
                t,
                DiagFunctionalReq::RAW_ID,
                &[0x23, 0x14, 0xFF, 0x00]
            ),
            None
        );
        let (resp, _) = ask(
            &mut tcu,
            t,
            DiagTcuPhysReq::RAW_ID,
            &[0x23, 0x14, 0xFF, 0x00],
        )
        .expect("NRC");
        assert_eq!(resp, vec![0x7F, 0x23, 0x11]);
    }

    #[test]
    fn an_obd_scan_tool_is_answered_on_the_physical_response_id() {
        let mut tcu = Tcu::default();
        let t = Duration::from_millis(5);
        // Standing, no gear: 0 km/h, PID A4 "no forward gear"; no DTC confirmed.
        let (resp, _) =
            ask(&mut tcu, t, DiagFunctionalReq::RAW_ID, &[0x01, 0x0D, 0xA4]).expect("01");
        assert_eq!(resp, vec![0x41, 0x0D, 0x00, 0xA4, 0x03, 0x00, 0x00, 0x00]);
        let (resp, _) = ask(&mut tcu, t, DiagFunctionalReq::RAW_ID, &[0x03]).expect("03");
        assert_eq!(resp, vec![0x43, 0x00]);
        // Three "PIDs supported" records: 16 bytes, a multi-frame answer.
        let (resp, _) = ask(
            &mut tcu,
            t,
            DiagTcuPhysReq::RAW_ID,
            &[0x01, 0x00, 0x20, 0x40],
        )
        .expect("00");
        assert_eq!(resp.len(), 16);
        assert_eq!(resp[..6], [0x41, 0x00, 0x00, 0x18, 0x00, 0x01]);
    }

    /// Steps the TCU alone from `from` to `to` (1 ms); its cyclic (non-diagnostic)
    /// frames sent meanwhile.
    fn cyclic_frames(tcu: &mut Tcu, from: Duration, to: Duration) -> usize {
        let mut n = 0;
        let mut now = from;
        while now < to {
            tcu.handle_timeout(now);
            n += std::iter::from_fn(|| tcu.poll_transmit())
                .filter(|f| f.standard_id() != Some(DiagTcuPhysResp::RAW_ID))
                .count();
            now += Duration::from_millis(1);
        }
        n
    }

    #[test]
    fn communication_control_silences_the_cyclic_frames_but_not_the_answers() {
        let mut tcu = Tcu::default();
        let ms = Duration::from_millis;
        let phys = DiagTcuPhysReq::RAW_ID;
        // TCU_ClutchCmd and TCU_Status every 10 ms, TCU_GearCmd 20, TCU_Diag 100
        // (all four at 0 ms).
        assert_eq!(cyclic_frames(&mut tcu, ms(0), ms(100)), 10 + 10 + 5 + 1);
        assert_eq!(
            ask(&mut tcu, ms(100), phys, &[0x10, 0x03]).map(|r| r.0[0]),
            Some(0x50)
        );
        assert_eq!(
            ask(&mut tcu, ms(101), phys, &[0x28, 0x01, 0x01]).map(|r| r.0),
            Some(vec![0x68, 0x01])
        );
        assert_eq!(cyclic_frames(&mut tcu, ms(102), ms(300)), 0);
        let (resp, _) = ask(&mut tcu, ms(300), phys, &[0x22, 0xF1, 0x86]).expect("answer");
        assert_eq!(resp, vec![0x62, 0xF1, 0x86, 0x03]);
        ask(&mut tcu, ms(301), phys, &[0x28, 0x00, 0x01]);
        // All four at once (each was due while silent), then at their cycles again.
        assert_eq!(cyclic_frames(&mut tcu, ms(302), ms(303)), 4);
        assert_eq!(cyclic_frames(&mut tcu, ms(303), ms(403)), 10 + 10 + 5 + 1);
    }

    #[test]
    fn a_hard_reset_falls_silent_for_its_time_then_restarts_in_default_session() {
        let mut tcu = Tcu::default();
        let ms = Duration::from_millis;
        let phys = DiagTcuPhysReq::RAW_ID;
        cyclic_frames(&mut tcu, ms(0), ms(50));
        ask(&mut tcu, ms(50), phys, &[0x10, 0x03]);
        let (resp, at) = ask(&mut tcu, ms(51), phys, &[0x11, 0x01]).expect("answer");
        assert_eq!((resp, at), (vec![0x51, 0x01], ms(51)));
        let silence = tcu.diag.hard_reset_silence();
        assert_eq!(silence, ms(500));
        assert_eq!(cyclic_frames(&mut tcu, ms(52), ms(300)), 0);
        let answer = ask(&mut tcu, ms(300), phys, &[0x3E, 0x00]);
        assert_eq!(answer, None, "no answers while rebooting");
        assert_eq!(cyclic_frames(&mut tcu, ms(400), ms(51) + silence), 0);
        assert!(
            cyclic_frames(&mut tcu, ms(551), ms(552)) > 0,
            "back at 551 ms"
        );
        assert_eq!(tcu.diagnostics().server().session(), 0x01);
        let events: Vec<_> = std::iter::from_fn(|| tcu.poll_event())
            .map(|e| e.kind.name())
            .collect();
        assert!(events.contains(&"EcuReset"), "{events:?}");
    }

    /// DRV_Inputs (P, no throttle) every 10 ms from `from` to `to`, the TCU stepped
    /// every millisecond; `counter` is the E2E alive counter, carried on.
    fn drive(tcu: &mut Tcu, from: Duration, to: Duration, counter: &mut u8) {
        use dct_dbc::{e2e, DrvInputs};
        let mut now = from;
        while now < to {
            if now.as_millis().is_multiple_of(10) {
                let mut m = DrvInputs::zeroed();
                e2e::protect(&mut m, *counter);
                *counter = (*counter + 1) % 15;
                tcu.handle_frame(now, &Frame::from_frame(&m));
            }
            tcu.handle_timeout(now);
            while tcu.poll_transmit().is_some() {}
            now += Duration::from_millis(1);
        }
    }

    /// The status of DTC C14000 DriverInputsLost, by 0x19 02 FF (which lists the
    /// DTCs with any status bit set: none is 0x00).
    fn driver_lost_status(tcu: &mut Tcu, at: Duration) -> u8 {
        let (resp, _) = ask(tcu, at, DiagTcuPhysReq::RAW_ID, &[0x19, 0x02, 0xFF]).expect("answer");
        let records = resp[3..].chunks(4);
        let r = records.into_iter().find(|r| r[..3] == [0xC1, 0x40, 0x00]);
        r.map_or(0x00, |r| r[3])
    }

    #[test]
    fn after_a_reset_a_healed_loss_is_no_longer_failed_and_a_clear_removes_it() {
        let mut tcu = Tcu::default();
        let ms = Duration::from_millis;
        let mut c = 0;
        drive(&mut tcu, ms(0), ms(200), &mut c);
        assert_eq!(
            driver_lost_status(&mut tcu, ms(190)),
            0x00,
            "tested, passed"
        );
        cyclic_frames(&mut tcu, ms(200), ms(300)); // the driver is lost
                                                   // testFailed, this cycle, pending, confirmed, since the clear, warning lamp.
        assert_eq!(driver_lost_status(&mut tcu, ms(300)), 0xAF);
        ask(&mut tcu, ms(301), DiagTcuPhysReq::RAW_ID, &[0x11, 0x03]);
        assert_eq!(
            driver_lost_status(&mut tcu, ms(302)),
            0x6C,
            "a new cycle, not tested"
        );
        drive(&mut tcu, ms(400), ms(600), &mut c);
        // Tested and passed in this cycle; pending until the cycle ends so.
        assert_eq!(driver_lost_status(&mut tcu, ms(600)), 0x2C);
        let phys = DiagTcuPhysReq::RAW_ID;
        ask(&mut tcu, ms(601), phys, &[0x14, 0xFF, 0xFF, 0xFF]);
        assert_eq!(
            driver_lost_status(&mut tcu, ms(601)),
            0x00,
            "as new, and passed"
        );
    }

    #[test]
    fn a_loss_ages_out_after_the_described_number_of_clean_operation_cycles() {
        let mut tcu = Tcu::default();
        let ms = Duration::from_millis;
        let phys = DiagTcuPhysReq::RAW_ID;
        let aging = |tcu: &mut Tcu, at| {
            let req = [0x19, 0x06, 0xC1, 0x40, 0x00, 0x02];
            ask(tcu, at, phys, &req).map(|r| r.0[6..].to_vec())
        };
        let mut c = 0;
        drive(&mut tcu, ms(0), ms(200), &mut c);
        cyclic_frames(&mut tcu, ms(200), ms(300)); // the driver is lost, in cycle 0
        let cycles = dct_uds::Description::tcu().aging_cycles;
        assert_eq!(cycles, 3);
        let mut t = 300;
        for n in 0..=cycles {
            // Record 02 (AgingCounter): the clean cycles ended so far.
            let want = n.saturating_sub(1);
            assert_eq!(aging(&mut tcu, ms(t)), Some(vec![0x02, want]), "cycle {n}");
            assert_eq!(
                driver_lost_status(&mut tcu, ms(t)) & 0x08,
                0x08,
                "confirmed"
            );
            ask(&mut tcu, ms(t + 1), phys, &[0x11, 0x03]);
            // Cycle n + 1, tested clean.
            drive(&mut tcu, ms(t + 10), ms(t + 200), &mut c);
            t += 200;
        }
        // Aged out: not confirmed, no counters, no snapshot; failed since the clear.
        assert_eq!(driver_lost_status(&mut tcu, ms(t)), 0x20);
        assert_eq!(aging(&mut tcu, ms(t)), Some(vec![]));
        let snap = ask(&mut tcu, ms(t), phys, &[0x19, 0x04, 0xC1, 0x40, 0x00, 0x01]);
        assert_eq!(
            snap.map(|r| r.0),
            Some(vec![0x59, 0x04, 0xC1, 0x40, 0x00, 0x20])
        );
    }

    #[test]
    fn dtc_setting_back_on_records_the_loss_that_began_while_it_was_off() {
        let mut tcu = Tcu::default();
        let ms = Duration::from_millis;
        let phys = DiagTcuPhysReq::RAW_ID;
        let mut c = 0;
        drive(&mut tcu, ms(0), ms(200), &mut c);
        ask(&mut tcu, ms(200), phys, &[0x10, 0x03]);
        ask(&mut tcu, ms(201), phys, &[0x85, 0x02]);
        cyclic_frames(&mut tcu, ms(202), ms(400));
        assert_eq!(
            driver_lost_status(&mut tcu, ms(400)),
            0x00,
            "frozen while off"
        );
        ask(&mut tcu, ms(401), phys, &[0x85, 0x01]);
        assert_eq!(driver_lost_status(&mut tcu, ms(401)), 0xAF);
        // And a recovery while off is found when it comes back on.
        ask(&mut tcu, ms(403), phys, &[0x85, 0x02]);
        drive(&mut tcu, ms(410), ms(600), &mut c);
        ask(&mut tcu, ms(600), phys, &[0x85, 0x01]);
        assert_eq!(driver_lost_status(&mut tcu, ms(600)), 0x2E);
    }

    #[test]
    fn an_ecu_reset_is_answered_even_behind_a_response_the_tester_stopped_reading() {
        let mut tcu = Tcu::default();
        let ms = Duration::from_millis;
        // A multi-frame response whose flow control never comes.
        let req =
            Frame::standard(DiagTcuPhysReq::RAW_ID, &[0x03, 0x22, 0xF1, 0x90]).expect("frame");
        tcu.handle_frame(ms(10), &req);
        let first: Vec<Frame> = std::iter::from_fn(|| tcu.poll_transmit())
            .filter(|f| f.standard_id() == Some(DiagTcuPhysResp::RAW_ID))
            .collect();
        assert_eq!(
            embedded_can::Frame::data(&first[0])[0] >> 4,
            1,
            "a first frame"
        );
        let (resp, at) =
            ask(&mut tcu, ms(20), DiagTcuPhysReq::RAW_ID, &[0x11, 0x03]).expect("0x51");
        assert_eq!((resp, at), (vec![0x51, 0x03], ms(20)));
    }

    #[test]
    fn a_clear_of_a_fault_still_present_takes_a_new_snapshot() {
        let mut tcu = Tcu::default();
        let ms = Duration::from_millis;
        let phys = DiagTcuPhysReq::RAW_ID;
        let mut c = 0;
        drive(&mut tcu, ms(0), ms(200), &mut c);
        cyclic_frames(&mut tcu, ms(200), ms(1000));
        while tcu.poll_event().is_some() {}
        ask(&mut tcu, ms(1000), phys, &[0x14, 0xFF, 0xFF, 0xFF]);
        // The clear ended testFailed, the monitor failed it again at once.
        let events: Vec<_> = std::iter::from_fn(|| tcu.poll_event())
            .filter_map(|e| match e.kind {
                EventKind::DtcHealed { code } => Some((e.at, code, 0)),
                EventKind::DtcRaised {
                    code, occurrences, ..
                } => Some((e.at, code, occurrences)),
                _ => None,
            })
            .collect();
        assert_eq!(events, vec![(ms(1000), 0xC140, 0), (ms(1000), 0xC140, 1)]);
        let (resp, _) = ask(
            &mut tcu,
            ms(1001),
            phys,
            &[0x19, 0x04, 0xC1, 0x40, 0x00, 0x01],
        )
        .expect("answer");
        // The record's last DID is OperatingTime (ms): the clear's instant.
        let t = u32::from_be_bytes(resp[resp.len() - 4..].try_into().expect("4 bytes"));
        assert_eq!(t, 1000);
    }

    #[test]
    fn communication_control_takes_the_subnets_of_this_bus() {
        let mut tcu = Tcu::default();
        let ms = Duration::from_millis;
        let phys = DiagTcuPhysReq::RAW_ID;
        ask(&mut tcu, ms(0), phys, &[0x10, 0x03]);
        for (ct, want) in [
            (0xF1, vec![0x68, 0x01]),
            (0x01, vec![0x68, 0x01]),
            (0x21, vec![0x7F, 0x28, 0x31]),
        ] {
            let resp = ask(&mut tcu, ms(1), phys, &[0x28, 0x01, ct]).map(|r| r.0);
            assert_eq!(resp, Some(want), "communicationType {ct:#04X}");
        }
    }
}
