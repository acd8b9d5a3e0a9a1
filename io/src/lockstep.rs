//! The lockstep protocol's frames (`SIM_Step`, `SIM_TcuAck`, `SIM_PlantAck`) for the
//! node binaries' `--clock lockstep` ([`crate::run::lockstep`]).
use crate::run::{Ack, Control, LockstepProtocol, Sender};
use crate::Frame;
use dct_dbc::{decode, MessageSpec, Messages, SimPlantAck, SimStep, SimStepSimStepNode, SimTcuAck};
use embedded_can::Frame as _;
use std::time::Duration;

/// Which node takes part.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Participant {
    Tcu,
    Plant,
}

/// The frame's sender by the DBC's transmitter of its ID (an unknown ID: the driver's
/// side), and the lockstep control frame it is, if one.
fn classify(f: &Frame) -> (Sender, Option<Control>) {
    let embedded_can::Id::Standard(id) = f.id() else {
        return (Sender::Driver, None);
    };
    let sender = match MessageSpec::by_id(id.as_raw()).map(|m| m.sender) {
        Some("TCU") => Sender::Tcu,
        Some("PLANT") => Sender::Plant,
        _ => Sender::Driver,
    };
    let control = match id.as_raw() {
        SimStep::RAW_ID => match decode(f.id(), f.data()) {
            Ok(Messages::SimStep(m)) => Control::Step {
                number: m.sim_step_number(),
                size: Duration::from_micros(u64::from(m.sim_step_size())),
                turn: m.sim_step_node_raw_val(),
                frames: u32::from(m.sim_step_driver_frames()),
            },
            // A SIM_Step with a wrong length: no step, and not a frame for the node.
            _ => Control::Other,
        },
        SimTcuAck::RAW_ID => match decode(f.id(), f.data()) {
            Ok(Messages::SimTcuAck(m)) => Control::Ack {
                number: m.sim_tcu_ack_step(),
                frames: u32::from(m.sim_tcu_ack_frames()),
            },
            _ => Control::Other,
        },
        SimPlantAck::RAW_ID => match decode(f.id(), f.data()) {
            Ok(Messages::SimPlantAck(m)) => Control::Ack {
                number: m.sim_plant_ack_step(),
                frames: u32::from(m.sim_plant_ack_frames()),
            },
            _ => Control::Other,
        },
        _ => return (sender, None),
    };
    (sender, Some(control))
}

/// A step's frame count as the 16-bit `SIM_*AckFrames` carries it. A node sends a few
/// frames per 10 ms step; more than 65535 in one step would need a step of minutes.
fn frames_field(frames: u32) -> u16 {
    u16::try_from(frames).unwrap_or(u16::MAX)
}

/// The protocol as `who` speaks it.
pub fn protocol(who: Participant) -> LockstepProtocol {
    let (me, turn) = match who {
        Participant::Tcu => (Sender::Tcu, SimStepSimStepNode::Tcu),
        Participant::Plant => (Sender::Plant, SimStepSimStepNode::Plant),
    };
    let ack: Ack = match who {
        Participant::Tcu => Box::new(|n, frames| {
            let mut m = SimTcuAck::zeroed();
            m.set_sim_tcu_ack_step_raw_val(n);
            m.set_sim_tcu_ack_frames_raw_val(frames_field(frames));
            Frame::from_frame(&m)
        }),
        Participant::Plant => Box::new(|n, frames| {
            let mut m = SimPlantAck::zeroed();
            m.set_sim_plant_ack_step_raw_val(n);
            m.set_sim_plant_ack_frames_raw_val(frames_field(frames));
            Frame::from_frame(&m)
        }),
    };
    LockstepProtocol {
        classify: Box::new(classify),
        me,
        turn: u8::from(turn),
        ack,
    }
}

/// The clock of a node binary: the wall clock, or lockstep time as `who`.
pub fn clock(lockstep: bool, who: Participant) -> crate::shell::Clock {
    if lockstep {
        crate::shell::Clock::Lockstep(protocol(who))
    } else {
        crate::shell::Clock::Realtime
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_are_decoded_and_acks_carry_the_step_number() {
        let p = protocol(Participant::Plant);
        let mut m = SimStep::zeroed();
        m.set_sim_step_number_raw_val(42);
        m.set_sim_step_size_raw_val(10_000);
        m.set_sim_step_node_raw_val(2);
        m.set_sim_step_driver_frames_raw_val(3);
        assert_eq!(
            (p.classify)(&Frame::from_frame(&m)),
            (
                Sender::Driver,
                Some(Control::Step {
                    number: 42,
                    size: Duration::from_millis(10),
                    turn: p.turn,
                    frames: 3,
                })
            )
        );
        let ack = (p.ack)(42, 7);
        match decode(ack.id(), ack.data()) {
            Ok(Messages::SimPlantAck(a)) => {
                assert_eq!((a.sim_plant_ack_step(), a.sim_plant_ack_frames()), (42, 7))
            }
            other => panic!("{other:?}"),
        }
        let acked = (
            Sender::Plant,
            Some(Control::Ack {
                number: 42,
                frames: 7,
            }),
        );
        assert_eq!((p.classify)(&ack), acked);
        let t = protocol(Participant::Tcu);
        let tcu_ack = (t.ack)(42, 70_000);
        assert_eq!(
            (p.classify)(&tcu_ack),
            (
                Sender::Tcu,
                Some(Control::Ack {
                    number: 42,
                    frames: 65_535
                })
            )
        );
        let drv = Frame::from_frame(&dct_dbc::DrvInputs::zeroed());
        assert_eq!((p.classify)(&drv), (Sender::Driver, None));
        let status = Frame::from_frame(&dct_dbc::TcuStatus::zeroed());
        assert_eq!((p.classify)(&status), (Sender::Tcu, None));
        let unknown = Frame::standard(0x7ff, &[]).unwrap();
        assert_eq!((p.classify)(&unknown), (Sender::Driver, None));
    }
}
