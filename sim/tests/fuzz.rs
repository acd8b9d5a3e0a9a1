//! Bad frames never panic, and never make a node send something wrong.
//!
//! proptest drives the TCU core and the plant core with random frames (known IDs
//! with random payloads, some with a valid E2E checksum so they get past the check;
//! wrong lengths; unknown standard and extended IDs; remote frames) at random
//! instants: 256 cases of 4000 frames, over a million frames a run, once with the
//! simple models and once with the paper models (the force-aided calibration, the
//! paper plant). After every event, each node's output must decode, carry valid E2E
//! values and stay in the DBC ranges, and the TCU must hold both clutches open while it
//! hears no plant. (The nodes are not wired to each other here: whether the car stays
//! safe when real frames go wrong is judged from the physics in `faults_paper.rs`.)
use dct_core::{extended_id, Frame, Node};
use dct_dbc::{decode, e2e, Messages, MESSAGES};
use dct_plant::force_aided::paper_plant;
use dct_plant::model::{ClutchActuator, Driveline};
use dct_plant::Plant;
use embedded_can::{Frame as _, Id, StandardId};
use proptest::prelude::*;
use std::time::Duration;

#[derive(Debug, Clone)]
struct Event {
    /// Time since the previous event [µs].
    dt_us: u32,
    /// 0..MESSAGES.len(): that message; then a random standard or extended ID.
    which: usize,
    raw_id: u32,
    dlc: u8,
    right_length: bool,
    data: [u8; 8],
    remote: bool,
    fix_e2e: Option<u8>,
}

fn event() -> impl Strategy<Value = Event> {
    (
        0u32..4000,
        0usize..MESSAGES.len() + 2,
        any::<u32>(),
        0u8..=8,
        prop::bool::weighted(0.8),
        any::<[u8; 8]>(),
        prop::bool::weighted(0.03),
        prop::option::weighted(0.5, 0u8..16),
    )
        .prop_map(
            |(dt_us, which, raw_id, dlc, right_length, data, remote, fix_e2e)| Event {
                dt_us,
                which,
                raw_id,
                dlc,
                right_length,
                data,
                remote,
                fix_e2e,
            },
        )
}

fn frame_of(e: &Event) -> Frame {
    let (id, dlc) = match e.which {
        k if k < MESSAGES.len() => {
            let spec = &MESSAGES[k];
            let dlc = if e.right_length {
                spec.dlc as u8
            } else {
                e.dlc
            };
            (Id::Standard(StandardId::new(spec.id).unwrap()), dlc)
        }
        k if k == MESSAGES.len() => (
            Id::Standard(StandardId::new((e.raw_id & 0x7ff) as u16).unwrap()),
            e.dlc,
        ),
        _ => (extended_id(e.raw_id & 0x1fff_ffff).unwrap(), e.dlc),
    };
    if e.remote {
        return Frame::new_remote(id, usize::from(dlc)).unwrap();
    }
    let data = &e.data[..usize::from(dlc)];
    let mut f = Frame::new(id, data).unwrap();
    if let (Some(counter), Ok(mut m)) = (e.fix_e2e, decode(id, data)) {
        if m.e2e_protect(counter) {
            f = Frame::new(id, m.data()).unwrap();
        }
    }
    f
}

/// Everything a node sends must be a well-formed frame of the matrix.
fn check_output(f: &Frame) -> Result<Messages, TestCaseError> {
    let m = decode(f.id(), f.data())
        .map_err(|e| TestCaseError::fail(format!("{f:?} does not decode: {e:?}")))?;
    prop_assert_eq!(f.dlc() as u64, m.spec().dlc);
    for s in m.spec().signals {
        let raw = m.raw_by_name(s.name).unwrap();
        let v = s.physical(raw);
        prop_assert!(
            v >= s.min - 1e-9 && v <= s.max + 1e-9,
            "{} = {} outside [{}, {}]",
            s.name,
            v,
            s.min,
            s.max
        );
    }
    match &m {
        Messages::TcuClutchCmd(c) => {
            prop_assert!(e2e::verify(c));
            prop_assert!(c.tcu_c1_mode_raw_val() <= 2 && c.tcu_c2_mode_raw_val() <= 2);
        }
        Messages::TcuGearCmd(g) => prop_assert!(e2e::verify(g)),
        _ => {}
    }
    Ok(m)
}

/// The events through `tcu` and `plant`: every output checked, the TCU's clutches open
/// while it hears no plant, the plant's forces finite, every frame counted.
fn fuzz<A: ClutchActuator, D: Driveline>(
    events: &[Event],
    mut tcu: dct_tcu::Tcu,
    mut plant: Plant<A, D>,
) -> Result<(), TestCaseError> {
    let mut now = Duration::ZERO;
    // A random diagnostic frame can be an ECUReset (02 11 01 / 02 11 03), which
    // restarts the TCU's volatile counters with it.
    let mut reset = false;
    for e in events {
        now += Duration::from_micros(u64::from(e.dt_us));
        let f = frame_of(e);
        // A decoder on its own: never panics, and what decodes re-encodes to the same bytes.
        if let Ok(m) = decode(f.id(), f.data()) {
            prop_assert_eq!(m.data(), f.data());
        }
        for node in [&mut tcu as &mut dyn Node, &mut plant] {
            node.handle_frame(now, &f);
            while node.poll_timeout().is_some_and(|t| t <= now) {
                node.handle_timeout(now);
            }
        }
        while let Some(out) = tcu.poll_transmit() {
            if let Messages::TcuClutchCmd(c) = check_output(&out)? {
                if !tcu.inputs().plant_ok {
                    prop_assert_eq!((c.tcu_c1_mode_raw_val(), c.tcu_c2_mode_raw_val()), (0, 0));
                }
            }
        }
        while let Some(out) = plant.poll_transmit() {
            check_output(&out)?;
        }
        while let Some(ev) = tcu.poll_event() {
            reset |= matches!(ev.kind, dct_core::EventKind::EcuReset { .. });
        }
        for k in 0..2 {
            let a = plant.actuator(k).unwrap();
            prop_assert!(a.normal_force_n.is_finite() && a.normal_force_n >= 0.0);
        }
    }
    let rx = tcu.rx_stats();
    if reset {
        prop_assert!(rx.frames < events.len() as u64);
    } else {
        prop_assert_eq!(rx.frames, events.len() as u64);
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn random_frames_never_break_the_tcu_or_the_plant(events in prop::collection::vec(event(), 4000)) {
        fuzz(&events, dct_tcu::Tcu::default(), dct_plant::SimplePlant::simple())?;
    }

    /// The same on the paper models: the force-aided calibration and the paper plant
    /// (the binaries' defaults), whose own decoding and physics get the bad frames.
    #[test]
    fn random_frames_never_break_the_paper_tcu_or_plant(events in prop::collection::vec(event(), 4000)) {
        let cal = dct_sim::paper::paper_calibration(dct_actuator::Variant::ForceAided);
        fuzz(&events, dct_tcu::Tcu::new(cal), paper_plant(dct_actuator::Variant::ForceAided))?;
    }
}
