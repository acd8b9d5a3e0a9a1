//! The `Node` contract (dct-core) held by the real cores on the paper models over a
//! whole drive: every `handle_timeout(now)` moves the deadline past `now`, and the
//! events come out in time order, each at the instant of the call that raised it.
use dct_core::{Event, Frame, Node, Timestamp};
use dct_sim::DriverScript;
use std::time::Duration;

/// Wraps a node and checks the contract on every call.
struct Checked<N> {
    node: N,
    name: &'static str,
    last_call: Timestamp,
    timeouts: u64,
    events: Vec<Event>,
}

impl<N: Node> Checked<N> {
    fn new(node: N, name: &'static str) -> Self {
        Checked {
            node,
            name,
            last_call: Timestamp::ZERO,
            timeouts: 0,
            events: Vec::new(),
        }
    }

    fn collect_events(&mut self, now: Timestamp) {
        while let Some(e) = self.node.poll_event() {
            assert_eq!(
                e.at, now,
                "{}: event {e:?} not stamped with its call",
                self.name
            );
            self.events.push(e);
        }
    }
}

impl<N: Node> Node for Checked<N> {
    fn handle_frame(&mut self, now: Timestamp, frame: &Frame) {
        assert!(now >= self.last_call);
        self.last_call = now;
        self.node.handle_frame(now, frame);
        self.collect_events(now);
    }

    fn handle_timeout(&mut self, now: Timestamp) {
        assert!(now >= self.last_call);
        self.last_call = now;
        self.node.handle_timeout(now);
        self.timeouts += 1;
        assert!(
            dct_core::deadline_moved_past(&self.node, now),
            "{}: deadline {:?} left at or before {now:?}",
            self.name,
            self.node.poll_timeout()
        );
        self.collect_events(now);
    }

    fn poll_transmit(&mut self) -> Option<Frame> {
        self.node.poll_transmit()
    }

    fn poll_timeout(&self) -> Option<Timestamp> {
        self.node.poll_timeout()
    }
}

#[test]
fn the_paper_cores_keep_the_node_contract_through_a_launch_and_two_upshifts() {
    let variant = dct_actuator::Variant::ForceAided;
    let mut tcu = Checked::new(
        dct_tcu::Tcu::new(dct_sim::paper::paper_calibration(variant)),
        "tcu",
    );
    let mut plant = Checked::new(dct_plant::force_aided::paper_plant(variant), "plant");
    let mut driver = Checked::new(
        dct_sim::ScriptedDriver::new(DriverScript::upshift(25.0)),
        "driver",
    );
    let mut ls = dct_io::run::Lockstep::new(3);
    ls.run_until(
        &mut [&mut driver, &mut tcu, &mut plant],
        Duration::from_secs(11),
        |_, _| {},
    )
    .unwrap();
    // 10 ms cycles over 11 s: at least 1100 calls each.
    assert!(tcu.timeouts >= 1100 && plant.timeouts >= 1100);
    let phases: Vec<_> = tcu
        .events
        .iter()
        .filter_map(|e| match e.kind {
            dct_core::EventKind::PhaseChanged {
                gear_actual,
                gear_target,
                phase,
            } => Some((gear_actual, gear_target, phase)),
            _ => None,
        })
        .collect();
    // The 1 -> 2 upshift goes through every phase in order, as TCU_Status reports it.
    let up: Vec<_> = phases
        .iter()
        .filter(|p| p.0 == 1 && p.1 == 2)
        .map(|p| p.2)
        .collect();
    assert_eq!(up, ["Fill", "Torque", "Inertia", "End"], "{phases:?}");
    assert_eq!(phases.last(), Some(&(3, 3, "Idle")), "ends in 3rd");
    assert!(
        tcu.events.iter().all(|e| !e.kind.is_fault()),
        "no fault in a clean run: {:?}",
        tcu.events
    );
    assert!(plant.events.iter().all(|e| !e.kind.is_fault()));
}
