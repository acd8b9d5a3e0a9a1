//! The lockstep protocol's frames (`SIM_Step`, `SIM_TcuAck`, `SIM_PlantAck`) for the
//! node binaries' `--clock lockstep` ([`crate::run::lockstep`]).
use crate::run::{Ack, Control, LockstepProtocol};
use crate::Frame;
use dct_dbc::{decode, Messages, SimPlantAck, SimStep, SimStepSimStepNode, SimTcuAck};
use embedded_can::Frame as _;
use std::time::Duration;

/// Which node takes part.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Participant {
    Tcu,
    Plant,
}

fn classify(who: Participant, f: &Frame) -> Option<Control> {
    let embedded_can::Id::Standard(id) = f.id() else {
        return None;
    };
    match id.as_raw() {
        SimStep::RAW_ID => match decode(f.id(), f.data()) {
            Ok(Messages::SimStep(m)) => Some(Control::Step {
                number: m.sim_step_number(),
                size: Duration::from_micros(u64::from(m.sim_step_size())),
                turn: m.sim_step_node_raw_val(),
            }),
            // A SIM_Step with a wrong length: no step, and not a frame for the node.
            _ => Some(Control::Other),
        },
        // The plant's turn follows the TCU's, on its acknowledgement.
        SimTcuAck::RAW_ID if who == Participant::Plant => match decode(f.id(), f.data()) {
            Ok(Messages::SimTcuAck(m)) => Some(Control::Go {
                number: m.sim_tcu_ack_step(),
            }),
            _ => Some(Control::Other),
        },
        SimTcuAck::RAW_ID | SimPlantAck::RAW_ID => Some(Control::Other),
        _ => None,
    }
}

/// The protocol as `who` speaks it.
pub fn protocol(who: Participant) -> LockstepProtocol {
    let me = match who {
        Participant::Tcu => SimStepSimStepNode::Tcu,
        Participant::Plant => SimStepSimStepNode::Plant,
    };
    let ack: Ack = match who {
        Participant::Tcu => Box::new(|n| {
            let mut m = SimTcuAck::zeroed();
            m.set_sim_tcu_ack_step_raw_val(n);
            Frame::from_frame(&m)
        }),
        Participant::Plant => Box::new(|n| {
            let mut m = SimPlantAck::zeroed();
            m.set_sim_plant_ack_step_raw_val(n);
            Frame::from_frame(&m)
        }),
    };
    LockstepProtocol {
        classify: Box::new(move |f| classify(who, f)),
        me: u8::from(me),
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
        assert_eq!(
            (p.classify)(&Frame::from_frame(&m)),
            Some(Control::Step {
                number: 42,
                size: Duration::from_millis(10),
                turn: p.me
            })
        );
        let ack = (p.ack)(42);
        match decode(ack.id(), ack.data()) {
            Ok(Messages::SimPlantAck(a)) => assert_eq!(a.sim_plant_ack_step(), 42),
            other => panic!("{other:?}"),
        }
        assert_eq!((p.classify)(&ack), Some(Control::Other));
        let mut tcu_ack = SimTcuAck::zeroed();
        tcu_ack.set_sim_tcu_ack_step_raw_val(42);
        let tcu_ack = Frame::from_frame(&tcu_ack);
        assert_eq!((p.classify)(&tcu_ack), Some(Control::Go { number: 42 }));
        let t = protocol(Participant::Tcu);
        assert_eq!((t.classify)(&tcu_ack), Some(Control::Other));
        let drv = Frame::from_frame(&dct_dbc::DrvInputs::zeroed());
        assert_eq!((p.classify)(&drv), None);
    }
}
