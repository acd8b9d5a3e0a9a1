//! The `plant` binary's command line: help, and the error for a missing interface.
use std::process::Command;

#[test]
fn missing_interface_is_a_one_line_error_naming_it() {
    let out = Command::new(env!("CARGO_BIN_EXE_plant"))
        .args(["--iface", "vcan9"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("'vcan9' does not exist"), "{err}");
    assert!(err.contains("ip link add dev vcan9 type vcan"), "{err}");
}

#[test]
fn help_explains_the_interface_option() {
    let out = Command::new(env!("CARGO_BIN_EXE_plant"))
        .arg("--help")
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("--iface") && text.contains("RUST_LOG") && text.contains("SIGTERM"),
        "{text}"
    );
}
