//! Diagnostics over an ISO-TP outside the core (the Linux kernel's, as the `tcu`
//! binary uses on SocketCAN): whole messages in and out, the core's own ISO-TP silent.
use dct_core::{Frame, Node};
use dct_dbc::{DiagFunctionalReq, DiagTcuPhysReq, DiagTcuPhysResp};
use dct_tcu::Tcu;
use std::time::Duration;

/// Runs `tcu` to `until` in 10 ms steps, returning the raw diagnostic frames it sent.
fn run(tcu: &mut Tcu, from: Duration, until: Duration) -> Vec<Frame> {
    let mut diag_frames = Vec::new();
    let mut now = from;
    while now <= until {
        while tcu.poll_timeout().is_some_and(|t| t <= now) {
            tcu.handle_timeout(now);
        }
        while let Some(f) = tcu.poll_transmit() {
            if f.standard_id() == Some(DiagTcuPhysResp::RAW_ID) {
                diag_frames.push(f);
            }
        }
        now += Duration::from_millis(10);
    }
    diag_frames
}

fn responses(tcu: &mut Tcu) -> Vec<Vec<u8>> {
    std::iter::from_fn(|| tcu.poll_diag_message()).collect()
}

#[test]
fn requests_and_responses_are_whole_messages_and_no_raw_diagnostic_frame_goes_out() {
    let mut tcu = Tcu::default();
    tcu.use_outside_isotp();
    run(&mut tcu, Duration::ZERO, Duration::from_millis(100));
    let t = Duration::from_millis(110);
    // The VIN: 20 bytes, a multi-frame response on the core's own ISO-TP.
    tcu.handle_diag_message(t, &[0x22, 0xF1, 0x90]);
    let got = responses(&mut tcu);
    assert_eq!(got.len(), 1);
    assert_eq!(got[0][..3], [0x62, 0xF1, 0x90]);
    assert_eq!(got[0].len(), 20);
    // A malformed one: its NRC.
    tcu.handle_diag_message(t, &[0x22, 0xF1]);
    assert_eq!(responses(&mut tcu), [vec![0x7F, 0x22, 0x13]]);
    // A functional single frame (raw, as ISO 15765-2 sends them): answered here too.
    let f = Frame::standard(
        DiagFunctionalReq::RAW_ID,
        &[0x02, 0x3E, 0x00, 0, 0, 0, 0, 0],
    )
    .expect("8 bytes");
    tcu.handle_frame(t, &f);
    assert_eq!(responses(&mut tcu), [vec![0x7E, 0x00]]);
    // Raw frames on the physical request ID belong to the outside ISO-TP: not served.
    let f = Frame::standard(DiagTcuPhysReq::RAW_ID, &[0x02, 0x3E, 0x00, 0, 0, 0, 0, 0])
        .expect("8 bytes");
    tcu.handle_frame(t, &f);
    assert!(responses(&mut tcu).is_empty());
    assert!(
        run(&mut tcu, t, Duration::from_millis(300)).is_empty(),
        "no raw frame on 0x7E9"
    );
}

#[test]
fn an_ecu_reset_answers_before_it_resets_and_the_port_stays_outside() {
    let mut tcu = Tcu::default();
    tcu.use_outside_isotp();
    run(&mut tcu, Duration::ZERO, Duration::from_millis(100));
    let t = Duration::from_millis(110);
    tcu.handle_diag_message(t, &[0x10, 0x03]);
    assert_eq!(responses(&mut tcu)[0][..2], [0x50, 0x03]);
    tcu.handle_diag_message(t, &[0x11, 0x03]);
    run(&mut tcu, t, t);
    assert_eq!(
        responses(&mut tcu),
        [vec![0x51, 0x03]],
        "the soft reset's answer survives it"
    );
    // After the reset: the default session, still over the outside ISO-TP.
    tcu.handle_diag_message(t + Duration::from_millis(10), &[0x22, 0xF1, 0x86]);
    assert_eq!(responses(&mut tcu), [vec![0x62, 0xF1, 0x86, 0x01]]);
}

#[test]
fn without_the_switch_messages_are_not_taken() {
    let mut tcu = Tcu::default();
    run(&mut tcu, Duration::ZERO, Duration::from_millis(100));
    tcu.handle_diag_message(Duration::from_millis(110), &[0x3E, 0x00]);
    assert!(responses(&mut tcu).is_empty());
}
