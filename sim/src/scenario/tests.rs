use super::*;
use dct_dbc::{DrvInputsDrvSelector as Sel, DrvInputsDrvShiftRequest as Req};

const BASE: &str = "name: t\nduration: 5\nevents:\n  - {at: 0.5, selector: D}\n";

fn scenarios_dir() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/scenarios")
}

fn err(extra: &str) -> String {
    match Scenario::parse(&format!("{BASE}{extra}"), "x.yaml") {
        Ok(_) => panic!("accepted: {extra}"),
        Err(e) => e.0,
    }
}

#[test]
fn every_shipped_scenario_loads() {
    let mut n = 0;
    for entry in std::fs::read_dir(scenarios_dir()).expect("tools/scenarios") {
        let path = entry.expect("dir entry").path();
        if path.extension().is_some_and(|e| e == "yaml") {
            let sc = Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"));
            assert!(
                sc.duration_s > 0.0 && !sc.name.is_empty(),
                "{}",
                path.display()
            );
            n += 1;
        }
    }
    assert!(n >= 6, "{n} scenario files");
}

#[test]
fn values_follow_the_timeline_with_start_state_steps_and_requests() {
    let sc = Scenario::load(scenarios_dir().join("hill_start.yaml")).expect("hill_start");
    let v = sc.inputs_at(0.0);
    assert_eq!(
        (v.selector, v.grade, v.brake),
        (u8::from(Sel::P), 8.0, 60.0)
    );
    assert_eq!(sc.inputs_at(0.5).selector, u8::from(Sel::D));
    assert_eq!(sc.inputs_at(2.29).throttle, 0.0);
    assert_eq!(sc.inputs_at(2.3).throttle, 35.0);
    let m = Scenario::load(scenarios_dir().join("manual_paddles.yaml")).expect("manual");
    assert_eq!(m.inputs_at(3.99).request, u8::from(Req::None));
    assert_eq!(m.inputs_at(4.0).request, u8::from(Req::Up));
    assert_eq!(m.inputs_at(4.09).request, u8::from(Req::Up));
    assert_eq!(m.inputs_at(4.1).request, u8::from(Req::None));
    assert_eq!(m.inputs_at(10.05).request, u8::from(Req::Down));
}

#[test]
fn a_ramp_runs_from_the_value_at_its_start_even_mid_ramp() {
    let sc = Scenario::parse(
        &format!("{BASE}  - {{at: 1, throttle: {{to: 50, over: 1}}}}\n  - {{at: 1.5, throttle: {{to: 0, over: 0.5}}}}\n"),
        "x.yaml",
    )
    .expect("ramps");
    assert_eq!(sc.inputs_at(0.99).throttle, 0.0);
    assert!((sc.inputs_at(1.2).throttle - 10.0).abs() < 1e-9);
    assert!((sc.inputs_at(1.5).throttle - 25.0).abs() < 1e-9);
    assert!((sc.inputs_at(1.75).throttle - 12.5).abs() < 1e-9);
    assert_eq!(sc.inputs_at(2.0).throttle, 0.0);
}

#[test]
fn the_final_frame_lifts_the_foot_and_is_the_last() {
    let sc = Scenario::parse(
        &format!("{BASE}  - {{at: 1, throttle: 30}}\n  - {{at: 4.95, shift: Up}}\n"),
        "x.yaml",
    )
    .expect("scenario");
    assert_eq!(sc.final_frame(), 500);
    assert_eq!(sc.end(), Timestamp::from_secs(5));
    let before = sc.frame_inputs(499);
    assert_eq!((before.throttle, before.request), (30.0, u8::from(Req::Up)));
    let last = sc.frame_inputs(500);
    assert_eq!((last.throttle, last.request), (0.0, u8::from(Req::None)));
    assert_eq!(last.selector, u8::from(Sel::D));
    assert_eq!(sc.last_frame(), Some(Timestamp::from_secs(5)));
}

#[test]
fn raw_values_round_half_to_even_as_cantools_does() {
    let s = signal("DRV_ThrottlePedal");
    assert_eq!(raw(s, 25.0), 250);
    assert_eq!(raw(s, 0.25), 2); // 0.25 / 0.1 = 2.5 exactly: half to even
    assert_eq!(raw(s, 0.35), 3); // 0.35 / 0.1 = 3.4999..: the f64 quotient decides, as in Python
    assert_eq!(raw(s, 100.0), 1000);
    assert_eq!(raw(signal("DRV_RoadGrade"), -25.6), -128);
}

#[test]
fn numbers_are_read_only_in_forms_yaml_1_1_and_1_2_agree_on() {
    for (s, v) in [
        ("12", 12.0),
        ("-3", -3.0),
        ("0.5", 0.5),
        ("1.", 1.0),
        (".5", 0.5),
        ("1.5e+3", 1500.0),
        ("0", 0.0),
    ] {
        assert_eq!(plain_number(s), Some(v), "{s}");
    }
    for s in [
        "010", "1e3", "1_000", "0x10", "-.5", "inf", ".nan", "1.5e3", "", "+", ".",
    ] {
        assert_eq!(plain_number(s), None, "{s}");
    }
}

#[test]
fn errors_name_file_line_and_field() {
    for (extra, expected) in [
        (
            "  - at: 1.0\n    throttle: abc\n",
            "x.yaml:6: events[1].throttle: expected a number 0..100, got 'abc'",
        ),
        (
            "  - {at: 1.0, throttle: 120}\n",
            "x.yaml:5: events[1].throttle: expected a number 0..100, got 120",
        ),
        (
            "  - {at: 1.0, grade: 30}\n",
            "x.yaml:5: events[1].grade: expected a number -25.6..25.4, got 30",
        ),
        (
            "  - {at: 1.0, thrttle: 5}\n",
            "x.yaml:5: events[1].thrttle: unknown field (expected one of at, throttle",
        ),
        (
            "  - {throttle: 5}\n",
            "x.yaml:5: events[1]: missing field 'at'",
        ),
        (
            "  - {at: 0.2, throttle: 5}\n",
            "x.yaml:5: events[1].at: 0.2 s is before the previous event's 0.5 s",
        ),
        (
            "  - {at: 9, throttle: 5}\n",
            "x.yaml:5: events[1].at: expected a number 0..5, got 9",
        ),
        (
            "  - {at: 1, selector: X}\n",
            "x.yaml:5: events[1].selector: expected one of P R N D M, got 'X'",
        ),
        (
            "  - {at: 1, throttle: {to: 50}}\n",
            "x.yaml:5: events[1].throttle: missing field 'over'",
        ),
        (
            "  - {at: 1, throttle: {to: 50, over: 0}}\n",
            "x.yaml:5: events[1].throttle.over: expected a number > 0, got 0",
        ),
        (
            "  - {at: 1, shift: Sideways}\n",
            "x.yaml:5: events[1].shift: expected one of Up Down, got 'Sideways'",
        ),
        (
            "  - {at: 1, shift: None}\n",
            "x.yaml:5: events[1].shift: expected one of Up Down, got 'None'",
        ),
        (
            "  - {at: 1, shift: Up}\n  - {at: 1.1, shift: Up}\n",
            "x.yaml:6: events[2].shift: starts at 1.1 s, less than two cycles",
        ),
        (
            "  - {at: 1, hold: 0.2}\n",
            "x.yaml:5: events[1].hold: only goes with 'shift'",
        ),
        (
            "  - {at: 1, shift: Up, hold: 0.01}\n",
            "x.yaml:5: events[1].hold: 0.01 s is less than two cycles (20 ms)",
        ),
        ("  - {at: 1}\n", "x.yaml:5: events[1]: no action"),
        (
            "  - {at: 1, throttle: 1e1}\n",
            "x.yaml:5: events[1].throttle: expected a number 0..100, got '1e1'",
        ),
        (
            "expect:\n  top_speed: 3\n",
            "x.yaml:6: expect.top_speed: unknown field",
        ),
        ("duration: 7\n", "x.yaml:5:"),
        ("  - {at: 1, throttle: [1, 2}\n", "x.yaml:5: not valid YAML"),
    ] {
        let msg = err(extra);
        assert!(
            msg.starts_with(expected),
            "{extra:?}:\n  got  {msg}\n  want {expected}"
        );
        assert!(!msg.contains('\n'), "{msg}");
    }
}

#[test]
fn top_level_errors() {
    let e = |text: &str| Scenario::parse(text, "x.yaml").map(|_| ()).unwrap_err().0;
    assert_eq!(
        e("name: t\nevents: []\n"),
        "x.yaml:1: missing field 'duration'"
    );
    assert_eq!(e(""), "x.yaml: empty file");
    assert_eq!(
        e("name: t\nduration: -1\nevents: []\n"),
        "x.yaml:2: duration: expected a number > 0, got -1"
    );
    assert_eq!(
        e("- 1\n"),
        "x.yaml:1: expected a mapping with name, duration, events, got a list"
    );
    assert!(e("name: t\n---\nname: u\n").contains("single document"));
    let missing = Scenario::load("/nonexistent/nope.yaml").unwrap_err().0;
    assert!(
        missing.starts_with("/nonexistent/nope.yaml: cannot read"),
        "{missing}"
    );
}

#[test]
fn the_driver_sends_the_final_frame_and_then_nothing() {
    use dct_core::Node;
    let sc = Scenario::parse(&format!("{BASE}  - {{at: 1, throttle: 30}}\n"), "x.yaml")
        .expect("scenario");
    let mut driver = crate::ScriptedDriver::new(sc);
    let mut frames = Vec::new();
    while let Some(t) = driver.poll_timeout() {
        assert!(t <= Timestamp::from_secs(5), "wakes at {t:?}");
        driver.handle_timeout(t);
        while let Some(f) = driver.poll_transmit() {
            frames.push(f);
        }
    }
    assert_eq!(frames.len(), 501);
    let decoded = |f: &dct_core::Frame| match dct_dbc::decode(
        embedded_can::Frame::id(f),
        embedded_can::Frame::data(f),
    ) {
        Ok(dct_dbc::Messages::DrvInputs(m)) => m,
        _ => panic!("not DRV_Inputs"),
    };
    assert_eq!(decoded(&frames[499]).drv_throttle_pedal_raw_val(), 300);
    assert_eq!(decoded(&frames[500]).drv_throttle_pedal_raw_val(), 0);
}
