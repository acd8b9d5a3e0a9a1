//! The `tcu` and `plant` binaries' command lines: help, the error for a missing
//! interface, and the errors for bad configuration files.
use std::process::Command;

const NODES: [&str; 2] = [env!("CARGO_BIN_EXE_tcu"), env!("CARGO_BIN_EXE_plant")];

#[test]
fn missing_interface_is_a_one_line_error_naming_it() {
    for bin in NODES {
        let out = Command::new(bin)
            .args(["--iface", "vcan9"])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{bin}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains("'vcan9' does not exist"), "{err}");
        assert!(err.contains("ip link add dev vcan9 type vcan"), "{err}");
    }
}

#[test]
fn help_explains_the_interface_option() {
    for bin in NODES {
        let out = Command::new(bin).arg("--help").output().unwrap();
        assert!(out.status.success(), "{bin}");
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            text.contains("--iface") && text.contains("RUST_LOG") && text.contains("SIGTERM"),
            "{text}"
        );
    }
}

#[test]
fn a_bad_schedule_file_is_a_one_line_error_naming_the_file_and_the_fault() {
    let dir = std::env::temp_dir().join(format!("tcu-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let builtin = include_str!("../../tcu/config/shift_schedule.toml");
    for (name, text, want) in [
        ("syntax.toml", "up_kmh = 1\n".to_string(), "line 1"),
        (
            "hysteresis.toml",
            builtin.replace("[12.0, 30.0]", "[16.0, 30.0]"),
            "hysteresis",
        ),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_tcu"))
            .arg("--schedule")
            .arg(&path)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{name}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains(name) && err.contains(want), "{err}");
    }
    let out = Command::new(env!("CARGO_BIN_EXE_tcu"))
        .args(["--schedule", "/nonexistent/schedule.toml"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot read the schedule"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_vehicle_profile_is_a_one_line_error_naming_the_file_and_field() {
    let dir = std::env::temp_dir().join(format!("dct-vehicle-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    let builtin = include_str!("../../vehicle/dct250.toml");
    std::fs::write(
        &bad,
        builtin.replacen("mu_static = 0.31", "mu_static = 0.2", 1),
    )
    .unwrap();
    for bin in NODES {
        let out = Command::new(bin)
            .args(["--iface", "vcan9", "--vehicle"])
            .arg(&bad)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{bin}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(
            err.contains("bad.toml") && err.contains("mu_static"),
            "{err}"
        );
        let missing = Command::new(bin)
            .args(["--vehicle", "/nonexistent/v.toml"])
            .output()
            .unwrap();
        assert_eq!(missing.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&missing.stderr).contains("/nonexistent/v.toml"));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn clutch_wear_is_checked_and_a_worn_plant_says_where_its_plates_touch() {
    let plant = env!("CARGO_BIN_EXE_plant");
    for (args, want) in [
        (vec!["--clutch-wear", "0.3"], "0.3 mm is outside 0..0.15 mm"),
        (vec!["--clutch-wear", "x"], "\"x\" is not a number of mm"),
        (vec!["--clutch-wear", "NaN"], "outside"),
        (
            vec!["--clutch-wear", "1,2,3"],
            "one value for both clutches, or ODD,EVEN",
        ),
        (vec!["--seized-actuator", "3"], "3 is not in 1..=2"),
        (
            vec!["--model", "simple", "--seized-actuator", "1"],
            "need --model paper",
        ),
        (
            vec!["--model", "simple", "--clutch-wear", "0.01"],
            "--clutch-wear and --seized-actuator need --model paper",
        ),
    ] {
        let out = Command::new(plant)
            .args(&args)
            .args(["--iface", "vcan9"])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(want), "{args:?}: {err}");
    }
    // Worn 0.04 mm (odd) and new (even): 9.305 and 8.292 rad (the README's table).
    let out = Command::new(plant)
        .args(["--clutch-wear", "0.04,0", "--iface", "vcan9"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("the plates touch at 9.305 rad, 8.292 rad of motor angle"),
        "{err}"
    );
}

#[test]
fn the_kernel_isotp_is_refused_where_there_is_no_socketcan_in_real_time() {
    for args in [
        vec!["--iface", "udp_multicast:239.74.163.9", "--isotp", "kernel"],
        vec![
            "--iface", "vcan9", "--clock", "lockstep", "--isotp", "kernel",
        ],
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_tcu"))
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("--isotp kernel needs a SocketCAN interface in real time"),
            "{args:?}: {err}"
        );
    }
}
