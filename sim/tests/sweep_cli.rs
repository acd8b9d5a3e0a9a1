//! `dct-sim sweep` and `dct-sim merge` as a user runs them (the binary): shards merged
//! give exactly the unsharded CSV, the threads do not change a row, a failing run is
//! listed with its replay command and that replay gives the same row and a candump log.
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const SIM: &str = env!("CARGO_BIN_EXE_dct-sim");

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn small() -> PathBuf {
    repo().join("tools/sweeps/upshift_small.yaml")
}

fn sim(args: &[&str]) -> Output {
    let out = Command::new(SIM).args(args).output().expect("dct-sim runs");
    eprintln!(
        "dct-sim {}: {}\n{}",
        args.join(" "),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// `dct-sim sweep FILE --out DIR --quiet`.
fn sweep(file: &Path, dir: &Path) -> Output {
    sim(&[
        "sweep",
        file.to_str().expect("utf-8"),
        "--out",
        dir.to_str().expect("utf-8"),
        "--quiet",
    ])
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dct-sweep-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn four_shards_merged_are_the_unsharded_sweep_row_for_row() {
    let d = tmp("shards");
    let dir = d.to_str().expect("utf-8 path");
    let file = small();
    let file = file.to_str().expect("utf-8 path");
    let whole = sim(&["sweep", file, "--out", dir, "--jobs", "2", "--quiet"]);
    assert!(
        matches!(whole.status.code(), Some(0 | 1)),
        "not a run's status"
    );
    let csv = read(&d.join("upshift_small.csv"));
    assert_eq!(csv.lines().count(), 1 + 16, "{csv}");
    assert!(
        d.join("upshift_small.png").exists()
            || !Path::new("/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf").exists()
    );
    let mut shards = Vec::new();
    for i in 0..4 {
        let shard = format!("{i}/4");
        let out = sim(&[
            "sweep", file, "--out", dir, "--jobs", "1", "--shard", &shard, "--quiet",
        ]);
        // 0 when every run of the shard passed, 1 when one failed
        assert!(matches!(out.status.code(), Some(0 | 1)), "shard {shard}");
        let p = d.join(format!("upshift_small.shard-{i}-of-4.csv"));
        assert_eq!(read(&p).lines().count(), 1 + 4);
        shards.push(p);
    }
    // in any order
    shards.reverse();
    let merged = d.join("merged.csv");
    let mut args = vec!["merge", "--out", merged.to_str().expect("utf-8")];
    args.extend(shards.iter().map(|p| p.to_str().expect("utf-8")));
    assert_eq!(sim(&args).status.code(), Some(0));
    assert_eq!(
        read(&merged),
        csv,
        "merged shards differ from the unsharded sweep"
    );
    // a lost shard is an error, not a smaller sweep
    let mut lost = vec!["merge", "--out", merged.to_str().expect("utf-8")];
    lost.extend(shards[1..].iter().map(|p| p.to_str().expect("utf-8")));
    let out = sim(&lost);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing"));
}

#[test]
fn each_row_measures_the_shift_and_a_failing_run_replays_alone() {
    let d = tmp("fail");
    // The same sweep with a jerk bound no shift meets: every run fails it, none stops the sweep.
    let strict = read(&small())
        .replace(
            "../scenarios/",
            &format!("{}/tools/scenarios/", repo().display()),
        )
        .replace("peak_jerk_m_s3: {max: 10}", "peak_jerk_m_s3: {max: 0.5}");
    let file = d.join("strict.yaml");
    std::fs::write(&file, strict).expect("write");
    let out = sweep(&file, &d);
    assert_eq!(out.status.code(), Some(1), "a failed run is exit status 1");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(stdout.matches("FAILED run").count(), 16, "{stdout}");
    let csv = read(&d.join("upshift_small.csv"));
    let header: Vec<&str> = csv.lines().next().expect("header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    for line in csv.lines().skip(1) {
        let r: Vec<&str> = line.split(',').collect();
        let num = |name: &str| r[col(name)].parse::<f64>().unwrap_or(f64::NAN);
        // The paper's shift: every run completes it, in about 0.9 s, and the physics' inertia
        // phase is within 40 % of the paper's 0.6 s; the motors stay under 50 W.
        assert_eq!(r[col("completed")], "1.000000", "{line}");
        assert!((0.6..1.3).contains(&num("shift_s")), "{line}");
        assert!((0.36..0.84).contains(&num("inertia_physical_s")), "{line}");
        assert!(num("peak_power_w") < 50.0, "{line}");
        assert!(num("motor_energy_j") > 0.5, "{line}");
        assert_eq!(r[col("pass")], "0");
        assert!(r[col("failures")].starts_with("peak_jerk_m_s3 "), "{line}");
    }
    // The replay command the report prints: the same row, and a candump log of the run.
    let line7 = csv.lines().nth(1 + 7).expect("run 7");
    let log = d.join("run-7.log");
    let replay = sim(&[
        "sweep",
        file.to_str().expect("utf-8"),
        "--run",
        "7",
        "--log",
        log.to_str().expect("utf-8"),
    ]);
    assert_eq!(replay.status.code(), Some(1));
    assert_eq!(
        String::from_utf8_lossy(&replay.stdout).lines().nth(1),
        Some(line7)
    );
    let text = read(&log);
    assert!(
        text.lines().count() > 5000,
        "{} lines",
        text.lines().count()
    );
    assert!(text.lines().all(|l| l.contains(" vcan0 ")));
}

#[test]
fn a_bad_sweep_file_is_exit_status_2_with_the_line() {
    let d = tmp("bad");
    let file = d.join("bad.yaml");
    std::fs::write(
        &file,
        "name: b\nscenario: x.yaml\nvary:\n  throttle: [20]\n",
    )
    .expect("write");
    let out = sim(&[
        "sweep",
        file.to_str().expect("utf-8"),
        "--out",
        d.to_str().expect("utf-8"),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.yaml:2: scenario:"), "{err}");
}

/// The README's table of tools/sweeps/upshift_small.yaml is a fresh run's CSV (the runs are
/// deterministic; the table rounds each figure and a fresh run must print the same digits).
/// `DCT_UPDATE_README=1 cargo test --release -p dct-sim --test sweep_cli readme` rewrites it.
#[test]
fn readme_sweep_table_is_a_fresh_run() {
    let d = tmp("readme");
    let file = small();
    let out = sweep(&file, &d);
    assert!(matches!(out.status.code(), Some(0 | 1)));
    let csv = read(&d.join("upshift_small.csv"));
    let header: Vec<&str> = csv.lines().next().expect("header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let mut t = String::from(
        "\n| run | throttle [%] | kiss error [rad] | torque phase (TCU) [s] | wear [mm] | shift (TCU) [s] | \
         torque phase (physics) [s] | inertia phase (physics) [s] | peak jerk [m/s^3] | motor energy [J] | pass |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for line in csv.lines().skip(1) {
        let r: Vec<&str> = line.split(',').collect();
        let num = |name: &str| r[col(name)].parse::<f64>().unwrap_or(f64::NAN);
        t.push_str(&format!(
            "| {} | {:.0} | {:+.1} | {:.2} | {:.2} | {:.3} | {:.3} | {:.3} | {:.1} | {:.2} | {} |\n",
            r[0],
            num("throttle"),
            num("kiss_error_rad"),
            num("torque_phase_s"),
            num("wear_mm"),
            num("shift_s"),
            num("torque_physical_s"),
            num("inertia_physical_s"),
            num("peak_jerk_m_s3"),
            num("motor_energy_j"),
            if r[col("pass")] == "1" { "yes" } else { "**no**" },
        ));
    }
    dct_sim::readme::check_generated_block(
        concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md"),
        "<!-- sweep table: generated by sim/tests/sweep_cli.rs (readme_sweep_table_is_a_fresh_run) -->",
        "<!-- end of sweep table -->",
        &t,
        "DCT_UPDATE_README=1 cargo test --release -p dct-sim --test sweep_cli readme",
    );
}
