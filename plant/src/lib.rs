//! The plant core: clutch actuators and the dual-clutch driveline behind CAN frames.
//!
//! [`Plant`] implements [`dct_core::Node`]. It reads `TCU_ClutchCmd`, `TCU_GearCmd`,
//! `TCU_Status` (the engine torque limit) and `DRV_Inputs`, integrates its models at
//! a fixed physics step, and reports `ACT1_Status`, `ACT2_Status`, `ACT_Power`,
//! `ENG_Status`, `DCT_Status`, `DCT_Torque` (all E2E protected, a counter each) and
//! `PLANT_Diag` at their DBC cycle times; losses and
//! E2E drops come out as [`dct_core::Event`]s. The physics sits behind the traits of
//! [`model`]: the paper's models are [`force_aided`] (the force-aided lever
//! actuators of `dct-actuator`) and [`driveline`] (the 4-DOF driveline); [`simple`]
//! holds first-order models for fast tests. No sockets, threads, clocks or logging:
//! the `plant` binary (crate dct-nodes) owns those.
#![forbid(unsafe_code)]

pub mod driveline;
pub mod force_aided;
pub mod model;
pub mod simple;

use dct_core::supervision::{Link, RxMonitor, Transition};
use dct_core::timer::{Timer, TimerTable};
use dct_core::{Event, EventKind, EventQueue, Frame, Node, Timestamp};
use dct_dbc::e2e;
use dct_dbc::*;
use model::*;
use std::collections::VecDeque;
use std::time::Duration;

/// Physics step. The simple models' fastest dynamics is the actuator's 25 ms position
/// lag; 1 ms resolves it with 25 steps, and the convergence test
/// (`sim/tests/simple_plant.rs`, `halving_the_physics_step_changes_little`) shows halving it changes the launch by
/// well under 1 %.
pub const PHYSICS_STEP: Duration = Duration::from_millis(1);

/// What this node counted of the frames it received.
pub use dct_dbc::RxStats;

/// Supervised messages, in the order of `Plant::monitors`. Reactions to a loss:
/// clutch commands -> both actuators release (the clutches are normally open);
/// gear commands -> the synchronisers hold the engaged gears; driver inputs -> no
/// throttle (the brake keeps its last value: a driver does not let go of the brake
/// because the bus failed).
const MONITORED: [&str; 3] = ["TCU_ClutchCmd", "TCU_GearCmd", "DRV_Inputs"];
const CLUTCH: usize = 0;
const GEAR: usize = 1;
const DRIVER: usize = 2;

/// The plant's status frames, each at its DBC cycle time, sent in this order when due
/// at the same instant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Tx {
    Act1Status,
    Act2Status,
    EngStatus,
    DctStatus,
    Diag,
    Power,
    Torque,
}

impl Timer for Tx {
    const ALL: &'static [Self] = &[
        Tx::Act1Status,
        Tx::Act2Status,
        Tx::EngStatus,
        Tx::DctStatus,
        Tx::Diag,
        Tx::Power,
        Tx::Torque,
    ];
    fn index(self) -> usize {
        self as usize
    }
}

impl Tx {
    fn cycle(self) -> Duration {
        match self {
            Tx::Act1Status => Act1Status::CYCLE,
            Tx::Act2Status => Act2Status::CYCLE,
            Tx::EngStatus => EngStatus::CYCLE,
            Tx::DctStatus => DctStatus::CYCLE,
            Tx::Diag => PlantDiag::CYCLE,
            Tx::Power => ActPower::CYCLE,
            Tx::Torque => DctTorque::CYCLE,
        }
    }
}

/// The plant node, generic over its physics.
pub struct Plant<A: ClutchActuator, D: Driveline> {
    actuators: [A; 2],
    driveline: D,
    commands: [ActuatorCommand; 2],
    inputs: DrivelineInputs,
    step: Duration,
    /// Physics time reached.
    sim_time: Timestamp,
    timers: TimerTable<Tx>,
    /// Alive counter of each status message (index: its `Tx`; PLANT_Diag is not
    /// protected and leaves its slot unused).
    counters: [e2e::AliveCounter; Tx::ALL.len()],
    clutch_e2e: e2e::Receiver,
    gear_e2e: e2e::Receiver,
    drv_e2e: e2e::Receiver,
    monitors: [RxMonitor; 3],
    tx: VecDeque<Frame>,
    rx: RxStats,
    events: EventQueue,
}

/// The plant with this version's simple models.
pub type SimplePlant = Plant<simple::SimpleActuator, simple::SimpleDriveline>;

impl SimplePlant {
    /// The simple models in the built-in vehicle.
    pub fn simple() -> Self {
        SimplePlant::simple_for(&dct_vehicle::Vehicle::builtin())
    }

    /// The simple models in `vehicle`.
    pub fn simple_for(vehicle: &dct_vehicle::Vehicle) -> Self {
        let a = simple::SimpleActuator::new(simple::SimpleActuatorParams::for_vehicle(vehicle));
        Plant::new(
            [a.clone(), a],
            simple::SimpleDriveline::new(simple::SimpleDrivelineParams::for_vehicle(vehicle)),
            PHYSICS_STEP,
        )
    }
}

impl<A: ClutchActuator, D: Driveline> Plant<A, D> {
    pub fn new(actuators: [A; 2], driveline: D, step: Duration) -> Self {
        Plant {
            actuators,
            driveline,
            commands: [ActuatorCommand::Open; 2],
            inputs: DrivelineInputs::default(),
            step,
            sim_time: Timestamp::ZERO,
            timers: TimerTable::all_at(Timestamp::ZERO),
            counters: Default::default(),
            clutch_e2e: e2e::Receiver::for_message::<TcuClutchCmd>(),
            gear_e2e: e2e::Receiver::for_message::<TcuGearCmd>(),
            drv_e2e: e2e::Receiver::for_message::<DrvInputs>(),
            monitors: [
                RxMonitor::for_cycle(TcuClutchCmd::CYCLE),
                RxMonitor::for_cycle(TcuGearCmd::CYCLE),
                RxMonitor::for_cycle(DrvInputs::CYCLE),
            ],
            tx: VecDeque::new(),
            rx: RxStats::default(),
            events: EventQueue::default(),
        }
    }

    pub fn actuator(&self, k: usize) -> Option<ActuatorState> {
        self.actuators.get(k).map(|a| a.state())
    }

    /// The model behind actuator `k` (0: clutch 1, 1: clutch 2), for what the bus does
    /// not carry (electrical power, the controller's reference, ...).
    pub fn actuator_model(&self, k: usize) -> Option<&A> {
        self.actuators.get(k)
    }

    pub fn driveline(&self) -> DrivelineState {
        self.driveline.state()
    }

    /// The driveline model itself, for what its state does not report.
    pub fn driveline_model(&self) -> &D {
        &self.driveline
    }

    pub fn rx_stats(&self) -> RxStats {
        self.rx
    }

    /// True while the clutch commands are lost and both actuators are held released.
    pub fn commands_lost(&self) -> bool {
        self.monitors[CLUTCH].link() == Link::Lost
    }

    /// Counts of the E2E checks of `TCU_ClutchCmd` and `TCU_GearCmd`.
    pub fn command_e2e(&self) -> [e2e::RxCounts; 2] {
        [self.clutch_e2e.counts(), self.gear_e2e.counts()]
    }

    /// Counts of the E2E check of `DRV_Inputs`.
    pub fn driver_e2e(&self) -> e2e::RxCounts {
        self.drv_e2e.counts()
    }

    /// A valid frame of supervised message `k`; false while it is still recovering.
    fn frame_ok(&mut self, now: Timestamp, k: usize) -> bool {
        match self.monitors[k].frame_ok(now) {
            Some(Transition::Established) => self.events.push(
                now,
                EventKind::LinkEstablished {
                    message: MONITORED[k],
                },
            ),
            Some(Transition::Recovered) => self.events.push(
                now,
                EventKind::LossHealed {
                    message: MONITORED[k],
                    reaction: "following it again",
                },
            ),
            _ => {}
        }
        self.monitors[k].is_ok()
    }

    fn supervise(&mut self, now: Timestamp) {
        for (k, name) in MONITORED.iter().enumerate() {
            if self.monitors[k].poll(now) != Some(Transition::Lost) {
                continue;
            }
            let reaction = match k {
                CLUTCH => "releasing both clutches",
                GEAR => "holding the engaged gears",
                _ => "no throttle",
            };
            self.events.push(
                now,
                EventKind::LossDetected {
                    message: name,
                    timeout: self.monitors[k].timeout(),
                    reaction,
                },
            );
            match k {
                CLUTCH => {
                    self.commands = [ActuatorCommand::Open; 2];
                    self.inputs.torque_limit_nm = None;
                    self.clutch_e2e.resync();
                }
                GEAR => {
                    self.inputs.preselect = self.driveline.state().engaged;
                    self.gear_e2e.resync();
                }
                _ => {
                    self.inputs.throttle_pct = 0.0;
                    self.drv_e2e.resync();
                }
            }
        }
    }

    /// Sets the road grade [rad] until the next `DRV_Inputs` frame carries one.
    pub fn set_grade(&mut self, grade_rad: f64) {
        self.inputs.grade_rad = grade_rad;
    }

    fn read(&mut self, now: Timestamp, msg: Messages) {
        match msg {
            Messages::TcuClutchCmd(m) => {
                let outcome = self.clutch_e2e.check(&m);
                if !outcome.act() {
                    if outcome.is_start() {
                        return; // the INITIAL frame only starts the sequence
                    }
                    self.e2e_dropped(now, CLUTCH, outcome);
                    return;
                }
                if !self.frame_ok(now, CLUTCH) {
                    return;
                }
                self.commands = clutch_commands(&m);
            }
            Messages::TcuGearCmd(m) => {
                let outcome = self.gear_e2e.check(&m);
                if !outcome.act() {
                    if outcome.is_start() {
                        return; // the INITIAL frame only starts the sequence
                    }
                    self.e2e_dropped(now, GEAR, outcome);
                    return;
                }
                if !self.frame_ok(now, GEAR) {
                    return;
                }
                // A target that is not available (SNA) carries no command: the shaft
                // holds the gear it has engaged, as when TCU_GearCmd is lost. A value
                // outside the DBC's table means "no gear" rather than a wrong one.
                let engaged = self.driveline.state().engaged;
                self.inputs.preselect[0] = match m.tcu_odd_gear_target() {
                    TcuGearCmdTcuOddGearTarget::Sna => engaged[0],
                    TcuGearCmdTcuOddGearTarget::_Other(_) => 0,
                    g => u8::from(g),
                };
                self.inputs.preselect[1] = match m.tcu_even_gear_target() {
                    TcuGearCmdTcuEvenGearTarget::Sna => engaged[1],
                    TcuGearCmdTcuEvenGearTarget::_Other(_) => 0,
                    g => u8::from(g),
                };
            }
            Messages::TcuStatus(m) => {
                // The engine follows the TCU's torque limit only while the TCU is
                // alive (its commands arrive); 400 Nm and above is "no limit" (DBC).
                // Not E2E protected: a forged frame can only lower the torque for a
                // cycle or lift a limit, never engage a clutch.
                let l = f64::from(m.tcu_engine_torque_limit());
                self.inputs.torque_limit_nm =
                    (self.monitors[CLUTCH].is_ok() && l < 400.0).then_some(l);
            }
            Messages::DrvInputs(m) => {
                // Pedals and grade reach the engine and the road only through the
                // same E2E check as the TCU's: a forged pedal must not move the car.
                let outcome = self.drv_e2e.check(&m);
                if !outcome.act() {
                    if outcome.is_start() {
                        return; // the INITIAL frame only starts the sequence
                    }
                    self.e2e_dropped(now, DRIVER, outcome);
                    return;
                }
                if !self.frame_ok(now, DRIVER) {
                    return;
                }
                self.inputs.throttle_pct = f64::from(m.drv_throttle_pedal()).clamp(0.0, 100.0);
                self.inputs.brake_pct = f64::from(m.drv_brake_pedal()).clamp(0.0, 100.0);
                // DRV_RoadGrade is rise over run in percent.
                self.inputs.grade_rad = (f64::from(m.drv_road_grade()) / 100.0).atan();
            }
            _ => self.rx.ignored += 1,
        }
    }

    fn advance_physics(&mut self, now: Timestamp) {
        let dt = self.step.as_secs_f64();
        while self.sim_time + self.step <= now {
            for k in 0..2 {
                self.actuators[k].step(dt, self.commands[k]);
                self.inputs.normal_force_n[k] = self.actuators[k].state().normal_force_n;
            }
            self.driveline.step(dt, &self.inputs);
            self.sim_time += self.step;
        }
    }

    /// A frame of supervised message `k` that E2E did not let through.
    fn e2e_dropped(&mut self, now: Timestamp, k: usize, outcome: e2e::Outcome) {
        self.rx.e2e_dropped += 1;
        self.events.push(
            now,
            EventKind::E2eDropped {
                message: MONITORED[k],
                verdict: outcome.name(),
            },
        );
    }

    fn report(&mut self, now: Timestamp) {
        for &timer in Tx::ALL {
            if !self.timers.is_due(timer, now) {
                continue;
            }
            self.timers.advance_past(timer, now, timer.cycle());
            let frame = match timer {
                Tx::Act1Status => self.actuator_frame(0),
                Tx::Act2Status => self.actuator_frame(1),
                Tx::EngStatus => self.engine_frame(),
                Tx::DctStatus => self.gearbox_frame(),
                Tx::Diag => Ok(self.diag_frame()),
                Tx::Power => self.power_frame(),
                Tx::Torque => self.torque_frame(),
            };
            match frame {
                Ok(f) => self.tx.push_back(f),
                Err(e) => self.events.push(
                    now,
                    EventKind::EncodeFailed {
                        detail: format!("{timer:?} not encoded: {e:?}"),
                    },
                ),
            }
        }
    }

    /// The next alive counter of `timer`'s message.
    fn counter(&mut self, timer: Tx) -> u8 {
        self.counters[timer.index()].next_value()
    }

    fn actuator_frame(&mut self, k: usize) -> Result<Frame, CanError> {
        let s = self.actuators[k].state();
        if k == 0 {
            let mut m = Act1Status::zeroed();
            m.set_act1_motor_angle_saturating(s.motor_angle_rad)?;
            m.set_act1_motor_current_saturating(s.motor_current_a)?;
            m.set_act1_motor_speed_saturating(s.motor_speed_rad_s)?;
            m.set_act1_normal_force_saturating(s.normal_force_n)?;
            e2e::protect(&mut m, self.counter(Tx::Act1Status));
            Ok(Frame::from_frame(&m))
        } else {
            let mut m = Act2Status::zeroed();
            m.set_act2_motor_angle_saturating(s.motor_angle_rad)?;
            m.set_act2_motor_current_saturating(s.motor_current_a)?;
            m.set_act2_motor_speed_saturating(s.motor_speed_rad_s)?;
            m.set_act2_normal_force_saturating(s.normal_force_n)?;
            e2e::protect(&mut m, self.counter(Tx::Act2Status));
            Ok(Frame::from_frame(&m))
        }
    }

    fn power_frame(&mut self) -> Result<Frame, CanError> {
        let mut m = ActPower::zeroed();
        m.set_act1_elec_power_saturating(self.actuators[0].state().electrical_power_w)?;
        m.set_act2_elec_power_saturating(self.actuators[1].state().electrical_power_w)?;
        e2e::protect(&mut m, self.counter(Tx::Power));
        Ok(Frame::from_frame(&m))
    }

    fn diag_frame(&self) -> Frame {
        let sat = |v: u64| u16::try_from(v).unwrap_or(u16::MAX);
        let mut d = PlantDiag::zeroed();
        d.set_plant_diag_e2e_dropped_raw_val(sat(self.rx.e2e_dropped));
        d.set_plant_diag_malformed_raw_val(sat(self.rx.malformed));
        d.set_plant_diag_unknown_raw_val(sat(self.rx.ignored));
        let losses: u64 = self.monitors.iter().map(|m| m.losses()).sum();
        d.set_plant_diag_timeouts_raw_val(u8::try_from(losses).unwrap_or(u8::MAX));
        d.set_plant_diag_commands_lost_raw_val(u8::from(self.commands_lost()));
        Frame::from_frame(&d)
    }

    fn engine_frame(&mut self) -> Result<Frame, CanError> {
        let d = self.driveline.state();
        let mut m = EngStatus::zeroed();
        m.set_eng_speed_saturating(d.engine_rpm)?;
        m.set_eng_torque_saturating(d.engine_torque_nm)?;
        m.set_eng_throttle_actual_saturating(d.throttle_pct)?;
        e2e::protect(&mut m, self.counter(Tx::EngStatus));
        Ok(Frame::from_frame(&m))
    }

    fn gearbox_frame(&mut self) -> Result<Frame, CanError> {
        let d = self.driveline.state();
        let mut m = DctStatus::zeroed();
        m.set_dct_input_speed1_saturating(d.input_rpm[0])?;
        m.set_dct_input_speed2_saturating(d.input_rpm[1])?;
        m.set_dct_output_speed_saturating(d.output_rpm)?;
        m.set_dct_vehicle_speed_saturating(d.vehicle_kmh)?;
        m.set_dct_odd_gear_engaged_raw_val(d.engaged[0]);
        m.set_dct_even_gear_engaged_raw_val(d.engaged[1]);
        e2e::protect(&mut m, self.counter(Tx::DctStatus));
        Ok(Frame::from_frame(&m))
    }

    fn torque_frame(&mut self) -> Result<Frame, CanError> {
        let d = self.driveline.state();
        let mut m = DctTorque::zeroed();
        m.set_dct_output_torque_saturating(d.output_torque_nm)?;
        e2e::protect(&mut m, self.counter(Tx::Torque));
        Ok(Frame::from_frame(&m))
    }
}

/// Both actuators' commands of a `TCU_ClutchCmd`. Open, and any mode outside the
/// DBC's table: the safe reaction is to release.
fn clutch_commands(m: &TcuClutchCmd) -> [ActuatorCommand; 2] {
    let c1 = match m.tcu_c1_mode() {
        TcuClutchCmdTcuC1Mode::Position => {
            ActuatorCommand::Position(f64::from(m.tcu_c1_position_target()))
        }
        TcuClutchCmdTcuC1Mode::Force => ActuatorCommand::Force(f64::from(m.tcu_c1_force_target())),
        TcuClutchCmdTcuC1Mode::Open | TcuClutchCmdTcuC1Mode::_Other(_) => ActuatorCommand::Open,
    };
    let c2 = match m.tcu_c2_mode() {
        TcuClutchCmdTcuC2Mode::Position => {
            ActuatorCommand::Position(f64::from(m.tcu_c2_position_target()))
        }
        TcuClutchCmdTcuC2Mode::Force => ActuatorCommand::Force(f64::from(m.tcu_c2_force_target())),
        TcuClutchCmdTcuC2Mode::Open | TcuClutchCmdTcuC2Mode::_Other(_) => ActuatorCommand::Open,
    };
    [c1, c2]
}

impl<A: ClutchActuator, D: Driveline> Node for Plant<A, D> {
    fn handle_frame(&mut self, now: Timestamp, frame: &Frame) {
        self.rx.frames += 1;
        // Physics catches up to the frame's arrival before the new command applies.
        self.advance_physics(now);
        match receive(frame) {
            Ok(m) => self.read(now, m),
            Err(why) => self.rx.count_rejected(why),
        }
    }

    fn handle_timeout(&mut self, now: Timestamp) {
        self.advance_physics(now);
        self.supervise(now);
        self.report(now);
    }

    fn poll_transmit(&mut self) -> Option<Frame> {
        self.tx.pop_front()
    }

    fn poll_timeout(&self) -> Option<Timestamp> {
        let deadlines = self.monitors.iter().filter_map(|m| m.deadline());
        let report = self.timers.next();
        // One physics step before a report, the steps up to then: the report's own
        // wake-up then integrates one step, not every step since the last frame, so
        // its frames leave on time however long the physics took (on a slow CPU the
        // status frames' largest gap came from that work). The steps and their inputs
        // are the same either way: a step uses the commands received before its end.
        let prewake = report
            .and_then(|t| t.checked_sub(self.step))
            .filter(|&t| t > self.sim_time);
        deadlines.chain(report).chain(prewake).min()
    }

    fn poll_event(&mut self) -> Option<Event> {
        self.events.pop()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Feeds `TCU_ClutchCmd` (clutch 1 mode and force) every 10 ms from `from` to
    /// `until`, returning the plant's frames.
    struct Bench {
        p: SimplePlant,
        counter: e2e::AliveCounter,
        now: Timestamp,
    }

    impl Bench {
        fn new() -> Self {
            Bench {
                p: SimplePlant::simple(),
                counter: Default::default(),
                now: Timestamp::ZERO,
            }
        }

        fn cmd(&mut self, mode1: u8, force1: f64) -> Frame {
            let mut m = TcuClutchCmd::zeroed();
            m.set_tcu_c1_mode_raw_val(mode1);
            m.set_tcu_c1_force_target_nearest(force1).unwrap();
            e2e::protect(&mut m, self.counter.next_value());
            Frame::from_frame(&m)
        }

        /// Runs to `until`, sending `cmd` every 10 ms unless it is `None`.
        fn run(&mut self, until: Timestamp, cmd: Option<(u8, f64)>) -> Vec<Frame> {
            let mut out = vec![];
            let mut next_cmd = self.now;
            loop {
                let t = self.p.poll_timeout().unwrap().min(next_cmd.max(self.now));
                if t > until {
                    break;
                }
                self.now = t;
                if let Some((mode, force)) = cmd {
                    if t >= next_cmd {
                        let f = self.cmd(mode, force);
                        self.p.handle_frame(t, &f);
                        next_cmd = t + Duration::from_millis(10);
                    }
                } else {
                    next_cmd = until + Duration::from_secs(1);
                }
                if self.p.poll_timeout().is_some_and(|d| d <= t) {
                    self.p.handle_timeout(t);
                }
                out.extend(std::iter::from_fn(|| self.p.poll_transmit()));
            }
            out
        }

        fn force(&self) -> f64 {
            self.p.actuator(0).unwrap().normal_force_n
        }
    }

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn every_status_frame_is_e2e_protected_with_a_counter_per_message() {
        let mut b = Bench::new();
        let frames = b.run(Duration::from_millis(300), Some((2, 1000.0)));
        let mut by_name: std::collections::BTreeMap<&str, Vec<Messages>> = Default::default();
        for f in &frames {
            let m = decode(embedded_can::Frame::id(f), embedded_can::Frame::data(f)).unwrap();
            by_name.entry(m.spec().name).or_default().push(m);
        }
        let protected: Vec<&str> = by_name
            .iter()
            .filter(|(_, ms)| ms[0].spec().e2e_data_id.is_some())
            .map(|(n, _)| *n)
            .collect();
        assert_eq!(
            protected,
            [
                "ACT1_Status",
                "ACT2_Status",
                "ACT_Power",
                "DCT_Status",
                "DCT_Torque",
                "ENG_Status"
            ]
        );
        for name in protected {
            let ms = &by_name[name];
            // 300 ms at 10 ms, both ends included.
            assert_eq!(ms.len(), 31, "{name}");
            for (n, m) in ms.iter().enumerate() {
                let spec = m.spec();
                let counter = m.raw_by_name(&format!("{}_AliveCounter", spec.name));
                assert_eq!(counter, Some((n % 15) as i64), "{name} frame {n}");
                let data_id = spec
                    .e2e_data_id
                    .and_then(|d| u16::try_from(d).ok())
                    .unwrap();
                assert_eq!(m.data()[0], e2e::crc(data_id, m.data()), "{name} frame {n}");
            }
        }
        // And the TCU's receivers act on all of them but the INITIAL frame.
        let mut rx = e2e::Receiver::for_message::<DctStatus>();
        let acted = by_name["DCT_Status"]
            .iter()
            .filter(|m| match m {
                Messages::DctStatus(d) => rx.check(d).act(),
                _ => false,
            })
            .count();
        assert_eq!((acted, rx.counts().initial), (30, 1));
    }

    #[test]
    fn force_command_closes_the_clutch_and_open_releases_it() {
        let mut b = Bench::new();
        b.run(500 * MS, Some((2, 2000.0)));
        assert!((b.force() - 2000.0).abs() < 20.0, "force {}", b.force());
        b.run(1000 * MS, Some((0, 0.0)));
        assert_eq!(b.force(), 0.0);
    }

    #[test]
    fn an_invalid_mode_releases_the_clutch() {
        let mut b = Bench::new();
        b.run(300 * MS, Some((2, 2000.0)));
        b.run(800 * MS, Some((3, 2000.0)));
        assert_eq!(b.force(), 0.0);
    }

    fn gear_cmd(counter: &mut e2e::AliveCounter, odd: u8, even: u8) -> Frame {
        let mut m = TcuGearCmd::zeroed();
        m.set_tcu_odd_gear_target_raw_val(odd);
        m.set_tcu_even_gear_target_raw_val(even);
        e2e::protect(&mut m, counter.next_value());
        Frame::from_frame(&m)
    }

    #[test]
    fn a_gear_target_not_available_holds_the_engaged_gear() {
        let mut b = Bench::new();
        let mut counter = e2e::AliveCounter::default();
        // Gears 1 and 2 commanded every 20 ms with both clutches open: both engage.
        while b.now < 1000 * MS {
            let f = gear_cmd(&mut counter, 1, 2);
            b.p.handle_frame(b.now, &f);
            let until = b.now + 20 * MS;
            b.run(until, Some((0, 0.0)));
        }
        assert_eq!(b.p.driveline.state().engaged, [1, 2]);
        let sna = u8::from(TcuGearCmdTcuOddGearTarget::Sna);
        assert_eq!(sna, u8::from(TcuGearCmdTcuEvenGearTarget::Sna));
        let f = gear_cmd(&mut counter, sna, sna);
        b.p.handle_frame(b.now, &f);
        assert_eq!(b.p.inputs.preselect, [1, 2], "SNA holds the engaged gears");
        // 2 is not in the odd shaft's table: no gear there, unlike SNA.
        let f = gear_cmd(&mut counter, 2, sna);
        b.p.handle_frame(b.now, &f);
        assert_eq!(b.p.inputs.preselect, [0, 2]);
    }

    #[test]
    fn lost_commands_release_both_clutches_within_the_timeout() {
        let mut b = Bench::new();
        b.run(500 * MS, Some((2, 2000.0)));
        assert!(!b.p.commands_lost());
        let last = b.now;
        // Silence: the monitor fires 2.5 cycles after the last frame, then the
        // actuator opens (its own dynamics: ~0.2 s to zero force).
        b.run(last + 24 * MS, None);
        assert!(!b.p.commands_lost());
        b.run(last + 26 * MS, None);
        assert!(b.p.commands_lost());
        b.run(last + 400 * MS, None);
        assert_eq!(b.force(), 0.0);
        // Commands return: followed again after three valid frames.
        b.run(last + 1000 * MS, Some((2, 1500.0)));
        assert!(!b.p.commands_lost());
        assert!((b.force() - 1500.0).abs() < 20.0, "force {}", b.force());
    }

    #[test]
    fn a_loss_and_its_end_are_events_with_the_reaction() {
        let mut b = Bench::new();
        b.run(500 * MS, Some((2, 2000.0)));
        let first: Vec<_> = std::iter::from_fn(|| b.p.poll_event()).collect();
        // The first frame (0 ms) is E2E's INITIAL one: the link starts with the second.
        assert_eq!(
            first.iter().map(|e| (e.at, &e.kind)).collect::<Vec<_>>(),
            [(
                10 * MS,
                &EventKind::LinkEstablished {
                    message: "TCU_ClutchCmd"
                }
            )]
        );
        let last = b.now;
        b.run(last + 100 * MS, None);
        b.run(last + 1000 * MS, Some((2, 1500.0)));
        let ev: Vec<_> = std::iter::from_fn(|| b.p.poll_event()).collect();
        let kinds: Vec<_> = ev.iter().map(|e| e.kind.name()).collect();
        assert_eq!(kinds, ["LossDetected", "LossHealed"], "{ev:?}");
        assert_eq!(
            ev[0].at,
            last + 25 * MS,
            "2.5 cycles of 10 ms after the last frame"
        );
        assert!(matches!(
            ev[0].kind,
            EventKind::LossDetected {
                message: "TCU_ClutchCmd",
                reaction: "releasing both clutches",
                ..
            }
        ));
    }

    #[test]
    fn an_unpadded_iso_tp_frame_is_not_read_and_not_malformed() {
        use dct_dbc::{DiagFunctionalReq, DiagTcuPhysReq, DiagTcuPhysResp};
        let mut b = Bench::new();
        // A tester's DiagnosticSessionControl without padding (can-isotp's default),
        // a padded one, the TCU's answer, and a TCU_ClutchCmd cut short.
        let short_req = Frame::standard(DiagTcuPhysReq::RAW_ID, &[0x02, 0x10, 0x03]);
        let padded = Frame::standard(
            DiagFunctionalReq::RAW_ID,
            &[0x02, 0x3E, 0x80, 0xCC, 0xCC, 0xCC, 0xCC, 0xCC],
        );
        let short_resp = Frame::standard(DiagTcuPhysResp::RAW_ID, &[0x02, 0x7E, 0x00]);
        let short_cmd = Frame::standard(TcuClutchCmd::RAW_ID, &[0x00; 3]);
        for f in [short_req, padded, short_resp, short_cmd] {
            b.p.handle_frame(b.now, &f.expect("a standard ID, 8 bytes at most"));
        }
        let rx = b.p.rx_stats();
        assert_eq!((rx.frames, rx.ignored, rx.malformed), (4, 3, 1), "{rx:?}");
    }

    #[test]
    fn wrong_crc_and_repeated_counters_are_dropped_and_counted() {
        let mut b = Bench::new();
        b.run(100 * MS, Some((2, 1000.0)));
        let mut bad = TcuClutchCmd::zeroed();
        bad.set_tcu_c1_mode_raw_val(2);
        bad.set_tcu_c1_force_target_nearest(3000.0).unwrap();
        e2e::protect(&mut bad, 3);
        bad.set_tcu_c1_force_target_nearest(4000.0).unwrap(); // CRC now wrong
        b.p.handle_frame(b.now, &Frame::from_frame(&bad));
        let again = b.cmd(2, 3000.0);
        b.p.handle_frame(b.now, &again);
        b.p.handle_frame(b.now, &again); // repeated counter
        assert_eq!(b.p.rx_stats().e2e_dropped, 2);
        let c = b.p.command_e2e()[0];
        assert_eq!((c.wrong_crc, c.repeated), (1, 1));
        let drops: Vec<_> = std::iter::from_fn(|| b.p.poll_event())
            .filter_map(|e| match e.kind {
                EventKind::E2eDropped { message, verdict } => Some((message, verdict)),
                _ => None,
            })
            .collect();
        assert_eq!(
            drops,
            [("TCU_ClutchCmd", "WRONGCRC"), ("TCU_ClutchCmd", "REPEATED")]
        );
    }

    fn drv(counter: u8, throttle: f64) -> Frame {
        let mut m = DrvInputs::zeroed();
        m.set_drv_throttle_pedal_nearest(throttle).unwrap();
        e2e::protect(&mut m, counter);
        Frame::from_frame(&m)
    }

    #[test]
    fn driver_inputs_pass_the_same_e2e_check_as_at_the_tcu() {
        let mut b = Bench::new();
        let t = b.now;
        b.p.handle_frame(t, &drv(0, 20.0));
        assert_eq!(
            b.p.inputs.throttle_pct, 0.0,
            "the INITIAL frame is not acted on"
        );
        b.p.handle_frame(t, &drv(1, 20.0));
        assert_eq!(b.p.inputs.throttle_pct, 20.0);
        let mut bad = DrvInputs::zeroed();
        bad.set_drv_throttle_pedal_nearest(90.0).unwrap();
        e2e::protect(&mut bad, 2);
        bad.set_drv_inputs_checksum_raw_val(bad.drv_inputs_checksum_raw_val() ^ 0x5A);
        b.p.handle_frame(t, &Frame::from_frame(&bad));
        b.p.handle_frame(t, &drv(9, 90.0)); // valid CRC, counter jump
        b.p.handle_frame(t, &drv(1, 90.0)); // valid CRC, repeated counter
        assert_eq!(
            b.p.inputs.throttle_pct, 20.0,
            "none of the three 90 % frames used"
        );
        b.p.handle_frame(t, &drv(2, 30.0));
        assert_eq!(b.p.inputs.throttle_pct, 30.0);
        let c = b.p.driver_e2e();
        assert_eq!(
            (c.acted, c.wrong_crc, c.wrong_sequence, c.repeated),
            (2, 1, 1, 1)
        );
        assert_eq!(b.p.rx_stats().e2e_dropped, 3);
        let diag = b.p.diag_frame();
        let d = PlantDiag::try_from(embedded_can::Frame::data(&diag)).unwrap();
        assert_eq!(d.plant_diag_e2e_dropped(), 3);
    }

    #[test]
    fn reports_every_status_frame_at_its_cycle_time() {
        let mut b = Bench::new();
        let frames = b.run(999 * MS, None);
        for (id, n) in [
            (Act1Status::RAW_ID, 100),
            (Act2Status::RAW_ID, 100),
            (EngStatus::RAW_ID, 100),
            (DctStatus::RAW_ID, 100),
            (PlantDiag::RAW_ID, 10),
        ] {
            let got = frames
                .iter()
                .filter(|f| f.standard_id() == Some(id))
                .count();
            assert_eq!(got, n, "id {id:#x}");
        }
    }

    #[test]
    fn wakes_one_physics_step_before_each_report_so_the_report_integrates_one_step() {
        let mut p = SimplePlant::simple();
        let step = p.step;
        let mut now = Timestamp::ZERO;
        let mut reports = 0;
        while now < 200 * MS {
            let Some(t) = p.poll_timeout() else {
                panic!("the plant always has a report due")
            };
            let from = p.sim_time;
            p.handle_timeout(t);
            let sent = std::iter::from_fn(|| p.poll_transmit()).count();
            if sent > 0 {
                reports += 1;
                // the steps since the last frame were integrated at the wake before
                assert!(
                    t - from <= step,
                    "a report at {t:?} integrated from {from:?}"
                );
            }
            now = t;
        }
        assert!(reports >= 20, "{reports} reports in 200 ms");
    }

    #[test]
    fn idles_at_the_idle_speed_with_clutches_open() {
        let mut b = Bench::new();
        b.run(3000 * MS, None);
        let d = b.p.driveline();
        assert!((d.engine_rpm - 800.0).abs() < 60.0, "idle {}", d.engine_rpm);
        assert_eq!(d.vehicle_kmh, 0.0);
    }
}
