//! The plant core: clutch actuators and the dual-clutch driveline behind CAN frames.
//!
//! [`Plant`] implements [`dct_bus::Node`]. It reads `TCU_ClutchCmd`, `TCU_GearCmd`
//! and `DRV_Inputs`, integrates its models at a fixed physics step, and reports
//! `ACT1_Status`, `ACT2_Status`, `ENG_Status` and `DCT_Status` at their DBC cycle
//! times. The physics sits behind the traits of [`model`]; the models of this
//! version are the deliberately simple ones of [`simple`].
#![forbid(unsafe_code)]

pub mod model;
pub mod simple;

use dct_bus::{Frame, Node, Timestamp};
use dct_dbc::*;
use model::*;
use std::collections::VecDeque;
use std::time::Duration;

/// Physics step. The simple models' fastest dynamics is the actuator's 25 ms position
/// lag; 1 ms resolves it with 25 steps, and the convergence test
/// (`sim/tests/upshift.rs`, `halving_the_physics_step_changes_little`) shows halving it changes the launch by
/// well under 1 %.
pub const PHYSICS_STEP: Duration = Duration::from_millis(1);

/// Counters of what the plant received.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct RxStats {
    pub frames: u64,
    pub ignored: u64,
    pub malformed: u64,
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
    next_status: [Timestamp; 4],
    tx: VecDeque<Frame>,
    rx: RxStats,
}

/// The plant with this version's simple models.
pub type SimplePlant = Plant<simple::SimpleActuator, simple::SimpleDriveline>;

impl SimplePlant {
    pub fn simple() -> Self {
        Plant::new(
            [
                simple::SimpleActuator::default_params(),
                simple::SimpleActuator::default_params(),
            ],
            simple::SimpleDriveline::new(simple::SimpleDrivelineParams::default()),
            PHYSICS_STEP,
        )
    }
}

impl simple::SimpleActuator {
    fn default_params() -> Self {
        simple::SimpleActuator::new(simple::SimpleActuatorParams::default())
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
            next_status: [Timestamp::ZERO; 4],
            tx: VecDeque::new(),
            rx: RxStats::default(),
        }
    }

    pub fn actuator(&self, k: usize) -> Option<ActuatorState> {
        self.actuators.get(k).map(|a| a.state())
    }

    pub fn driveline(&self) -> DrivelineState {
        self.driveline.state()
    }

    pub fn rx_stats(&self) -> RxStats {
        self.rx
    }

    /// Sets the road grade [rad] (scenario input; not on the bus in this version).
    pub fn set_grade(&mut self, grade_rad: f64) {
        self.inputs.grade_rad = grade_rad;
    }

    fn read(&mut self, msg: Messages) {
        match msg {
            Messages::TcuClutchCmd(m) => {
                let c1 = command(
                    m.tcu_c1_mode_raw_val(),
                    m.tcu_c1_force_target(),
                    m.tcu_c1_position_target(),
                );
                let c2 = command(
                    m.tcu_c2_mode_raw_val(),
                    m.tcu_c2_force_target(),
                    m.tcu_c2_position_target(),
                );
                self.commands = [c1, c2];
            }
            Messages::TcuGearCmd(m) => {
                let odd = m.tcu_odd_gear_target_raw_val();
                let even = m.tcu_even_gear_target_raw_val();
                // Values outside the tables mean "no gear" rather than a wrong one.
                self.inputs.preselect[0] = if matches!(odd, 1 | 3 | 5) { odd } else { 0 };
                self.inputs.preselect[1] = if matches!(even, 2 | 4 | 6 | 7) {
                    even
                } else {
                    0
                };
            }
            Messages::DrvInputs(m) => {
                self.inputs.throttle_pct = f64::from(m.drv_throttle_pedal()).clamp(0.0, 100.0);
                self.inputs.brake_pct = f64::from(m.drv_brake_pedal()).clamp(0.0, 100.0);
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

    fn report(&mut self, now: Timestamp) {
        let cycles = [
            Act1Status::CYCLE,
            Act2Status::CYCLE,
            EngStatus::CYCLE,
            DctStatus::CYCLE,
        ];
        for (i, cycle) in cycles.iter().enumerate() {
            if now < self.next_status[i] {
                continue;
            }
            while self.next_status[i] <= now {
                self.next_status[i] += *cycle;
            }
            let frame = match i {
                0 | 1 => self.actuator_frame(i),
                2 => self.engine_frame(),
                _ => self.gearbox_frame(),
            };
            match frame {
                Ok(f) => self.tx.push_back(f),
                Err(e) => tracing::warn!("status frame {i} not encoded: {e:?}"),
            }
        }
    }

    fn actuator_frame(&self, k: usize) -> Result<Frame, CanError> {
        let s = self.actuators[k].state();
        if k == 0 {
            let mut m = Act1Status::zeroed();
            m.set_act1_motor_angle_saturating(s.motor_angle_rad)?;
            m.set_act1_motor_current_saturating(s.motor_current_a)?;
            m.set_act1_motor_speed_saturating(s.motor_speed_rad_s)?;
            m.set_act1_normal_force_saturating(s.normal_force_n)?;
            Ok(Frame::from_frame(&m))
        } else {
            let mut m = Act2Status::zeroed();
            m.set_act2_motor_angle_saturating(s.motor_angle_rad)?;
            m.set_act2_motor_current_saturating(s.motor_current_a)?;
            m.set_act2_motor_speed_saturating(s.motor_speed_rad_s)?;
            m.set_act2_normal_force_saturating(s.normal_force_n)?;
            Ok(Frame::from_frame(&m))
        }
    }

    fn engine_frame(&self) -> Result<Frame, CanError> {
        let d = self.driveline.state();
        let mut m = EngStatus::zeroed();
        m.set_eng_speed_saturating(d.engine_rpm)?;
        m.set_eng_torque_saturating(d.engine_torque_nm)?;
        m.set_eng_throttle_actual_saturating(d.throttle_pct)?;
        Ok(Frame::from_frame(&m))
    }

    fn gearbox_frame(&self) -> Result<Frame, CanError> {
        let d = self.driveline.state();
        let mut m = DctStatus::zeroed();
        m.set_dct_input_speed1_saturating(d.input_rpm[0])?;
        m.set_dct_input_speed2_saturating(d.input_rpm[1])?;
        m.set_dct_output_speed_saturating(d.output_rpm)?;
        m.set_dct_vehicle_speed_saturating(d.vehicle_kmh)?;
        m.set_dct_output_torque_saturating(d.output_torque_nm)?;
        m.set_dct_odd_gear_engaged_raw_val(d.engaged[0]);
        m.set_dct_even_gear_engaged_raw_val(d.engaged[1]);
        Ok(Frame::from_frame(&m))
    }
}

fn command(mode: u8, force: f32, position: f32) -> ActuatorCommand {
    match mode {
        1 => ActuatorCommand::Position(f64::from(position)),
        2 => ActuatorCommand::Force(f64::from(force)),
        // Open, and any invalid mode: the safe reaction is to release.
        _ => ActuatorCommand::Open,
    }
}

impl<A: ClutchActuator, D: Driveline> Node for Plant<A, D> {
    fn handle_frame(&mut self, now: Timestamp, frame: &Frame) {
        self.rx.frames += 1;
        // Physics catches up to the frame's arrival before the new command applies.
        self.advance_physics(now);
        if embedded_can::Frame::is_remote_frame(frame) {
            self.rx.ignored += 1;
            return;
        }
        match decode(
            embedded_can::Frame::id(frame),
            embedded_can::Frame::data(frame),
        ) {
            Ok(m) => self.read(m),
            Err(CanError::UnknownMessageId(_)) => self.rx.ignored += 1,
            Err(_) => self.rx.malformed += 1,
        }
    }

    fn handle_timeout(&mut self, now: Timestamp) {
        self.advance_physics(now);
        self.report(now);
    }

    fn poll_transmit(&mut self) -> Option<Frame> {
        self.tx.pop_front()
    }

    fn poll_timeout(&self) -> Option<Timestamp> {
        self.next_status.iter().min().copied()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clutch_cmd(mode1: u8, force1: f64) -> Frame {
        let mut m = TcuClutchCmd::zeroed();
        m.set_tcu_c1_mode_raw_val(mode1);
        m.set_tcu_c1_force_target_nearest(force1).unwrap();
        dct_dbc::e2e::protect(&mut m, 0);
        Frame::from_frame(&m)
    }

    fn run_to(p: &mut SimplePlant, until: Duration) -> Vec<Frame> {
        let mut out = vec![];
        while let Some(t) = p.poll_timeout().filter(|t| *t <= until) {
            p.handle_timeout(t);
            out.extend(std::iter::from_fn(|| p.poll_transmit()));
        }
        out
    }

    #[test]
    fn force_command_closes_the_clutch_and_open_releases_it() {
        let mut p = SimplePlant::simple();
        p.handle_frame(Duration::ZERO, &clutch_cmd(2, 2000.0));
        run_to(&mut p, Duration::from_millis(500));
        let f = p.actuator(0).unwrap().normal_force_n;
        assert!((f - 2000.0).abs() < 20.0, "force {f}");
        p.handle_frame(Duration::from_millis(500), &clutch_cmd(0, 0.0));
        run_to(&mut p, Duration::from_millis(1000));
        assert_eq!(p.actuator(0).unwrap().normal_force_n, 0.0);
    }

    #[test]
    fn an_invalid_mode_releases_the_clutch() {
        let mut p = SimplePlant::simple();
        p.handle_frame(Duration::ZERO, &clutch_cmd(2, 2000.0));
        run_to(&mut p, Duration::from_millis(300));
        p.handle_frame(Duration::from_millis(300), &clutch_cmd(3, 2000.0));
        run_to(&mut p, Duration::from_millis(800));
        assert_eq!(p.actuator(0).unwrap().normal_force_n, 0.0);
    }

    #[test]
    fn reports_every_status_frame_at_its_cycle_time() {
        let mut p = SimplePlant::simple();
        let frames = run_to(&mut p, Duration::from_millis(999));
        for id in [
            Act1Status::RAW_ID,
            Act2Status::RAW_ID,
            EngStatus::RAW_ID,
            DctStatus::RAW_ID,
        ] {
            let n = frames
                .iter()
                .filter(|f| f.standard_id() == Some(id))
                .count();
            assert_eq!(n, 100, "id {id:#x}");
        }
    }

    #[test]
    fn idles_at_the_idle_speed_with_clutches_open() {
        let mut p = SimplePlant::simple();
        run_to(&mut p, Duration::from_secs(3));
        let d = p.driveline();
        assert!((d.engine_rpm - 800.0).abs() < 60.0, "idle {}", d.engine_rpm);
        assert_eq!(d.vehicle_kmh, 0.0);
    }
}
