//! The `dct-paper` command line: help of each subcommand, and user errors as one line on
//! standard error with a non-zero exit (no panic).
use std::path::PathBuf;
use std::process::{Command, Output};

fn dct_paper(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dct-paper"))
        .args(args)
        .output()
        .expect("dct-paper runs")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dct-paper-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp folder");
    d
}

/// One line on stderr, exit 1, no panic message.
fn assert_one_line_error(out: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.starts_with("dct-paper: ") && err.contains(needle),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn help_names_every_subcommand_and_its_options() {
    let top = dct_paper(&["--help"]);
    assert!(top.status.success());
    let text = String::from_utf8_lossy(&top.stdout);
    for cmd in ["actuator", "shift", "all"] {
        assert!(text.contains(cmd), "{text}");
    }
    let act = String::from_utf8_lossy(&dct_paper(&["actuator", "--help"]).stdout).to_string();
    assert!(
        act.contains("--out <DIR>") && act.contains("--params <FILE>"),
        "{act}"
    );
    let all = String::from_utf8_lossy(&dct_paper(&["all", "--help"]).stdout).to_string();
    assert!(
        all.contains("DIR/actuator") && all.contains("DIR/shift"),
        "{all}"
    );
}

#[test]
fn missing_params_file_is_one_line() {
    let d = scratch("missing");
    let f = d.join("nope.toml");
    let out = dct_paper(&[
        "actuator",
        "--params",
        f.to_str().unwrap(),
        "--out",
        d.join("o").to_str().unwrap(),
    ]);
    assert_one_line_error(&out, "nope.toml");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bad_params_file_is_one_line_with_its_position() {
    let d = scratch("bad");
    let f = d.join("bad.toml");
    std::fs::write(&f, "[supply]\nvoltage_v = =\n").unwrap();
    let out = dct_paper(&[
        "actuator",
        "--params",
        f.to_str().unwrap(),
        "--out",
        d.join("o").to_str().unwrap(),
    ]);
    assert_one_line_error(&out, "line 2");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn out_of_range_parameter_is_one_line_naming_it() {
    let d = scratch("range");
    let f = d.join("range.toml");
    let text = dct_actuator::params::DEFAULT_TOML.replacen("voltage_v = ", "voltage_v = -", 1);
    std::fs::write(&f, text).unwrap();
    let out = dct_paper(&[
        "actuator",
        "--params",
        f.to_str().unwrap(),
        "--out",
        d.join("o").to_str().unwrap(),
    ]);
    assert_one_line_error(&out, "supply.voltage_v");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn unwritable_output_folder_is_one_line() {
    // a regular file where the folder should be: fails for root too
    let d = scratch("unwritable");
    let file = d.join("a-file");
    std::fs::write(&file, "").unwrap();
    let out_dir = file.join("out");
    for cmd in ["actuator", "shift", "all"] {
        let out = dct_paper(&[cmd, "--out", out_dir.to_str().unwrap()]);
        assert_one_line_error(&out, "a-file");
    }
    let _ = std::fs::remove_dir_all(&d);
}
