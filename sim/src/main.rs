//! `dct-sim`: the 1 -> 2 upshift at a given throttle, in one process and in virtual
//! time, written as a candump log; `dct-sim scenario FILE --out LOG` plays a scenario
//! file (tools/scenarios/*.yaml). (The paper's Figures 21 and 22 from the same closed
//! loop: `dct-paper shift`.)
use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};
use dct_io::candump::LogWriter;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::Duration;

mod sweep_cli;

/// Runs the TCU, the plant and a scripted driver together on the in-process bus,
/// in virtual time (much faster than real time, identical on every run), and writes
/// every frame to a candump-format log that `cantools decode`, canplayer and the
/// tools in tools/ read.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    /// Accelerator pedal after the selector moves to D [%].
    #[arg(long, default_value_t = 25.0, value_parser = pedal)]
    throttle: f64,
    /// Simulated time to run [s].
    #[arg(long, default_value_t = 8.0)]
    duration: f64,
    /// Where to write the candump log ("-" for standard output).
    #[arg(long, default_value = "upshift.log")]
    out: PathBuf,
    /// Interface name written into the log lines.
    #[arg(long, default_value = "vcan0")]
    iface: String,
    /// Plant physics (and the TCU calibration that goes with it), as `plant --model`.
    #[arg(long, value_enum, default_value_t = Model::Paper)]
    model: Model,
    #[command(subcommand)]
    cmd: Option<Cmd>,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Model {
    /// Force-aided lever actuators and the 4-DOF driveline.
    Paper,
    /// First-order actuators and a rigid driveline.
    Simple,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Plays a scenario file (tools/scenarios/README.md) as the driver against the TCU
    /// and the plant of --model, in virtual time as `dct-replay --clock lockstep` does
    /// (t = 0 at the first DRV_Inputs frame, the final frame with the foot off after
    /// `duration`), writes the candump log up to that final frame's step and prints a
    /// one-line summary. The Python tools check the `expect:` block on the log
    /// (`dct_tools.scenario.evaluate`, as tests/test_sim_scenarios.py does). Exit status
    /// 2 for a bad file.
    //
    // With --model paper the TCU is calibrated as the `tcu` binary is
    // (`Calibration::force_aided`, the vehicle profile's), so the log is the one
    // `dct-replay --clock lockstep` records against `tcu` and `plant`.
    Scenario {
        /// The scenario (YAML).
        file: PathBuf,
        /// Where to write the candump log ("-" for standard output).
        #[arg(long)]
        out: PathBuf,
        /// Interface name written into the log lines.
        #[arg(long, default_value = "vcan0")]
        iface: String,
    },
    /// Runs the TCU and the paper plant in lockstep virtual time with the rest of the
    /// bus (a driver, diagnostic testers) in the process that feeds standard input: it
    /// sends candump lines and `run MS`, and reads back every frame the TCU and the
    /// plant sent, then `at SECONDS`; `plant off` / `plant on` kill and restart the
    /// plant. The protocol is in sim/src/serve.rs; tools/dct_tools/simlink.py speaks it
    /// (udsoncan's client over can-isotp in virtual time). A summary goes to standard
    /// error at the end; exit status 1 if the input could not be read.
    //
    // The `tcu` binary's calibration (`Calibration::force_aided`), as `scenario`.
    Serve {
        /// Also write every frame (the other side's too) to this candump log.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Interface name written into the candump lines.
        #[arg(long, default_value = "vcan0")]
        iface: String,
        /// Lining wear of the plant's clutches [mm], as `plant --clutch-wear`.
        #[arg(long, value_name = "MM[,MM]", value_parser = dct_plant::force_aided::parse_wear, default_value = "0")]
        clutch_wear: [f64; 2],
    },
    /// Runs a sweep file (tools/scenarios/README.md, "Sweeps"): its scenario once for every
    /// combination of the parameters it varies (throttle, grade, kiss-point error,
    /// torque-phase length, lining wear), each in virtual time against the TCU (the `tcu`
    /// binary's calibration) and the paper plant, on all cores. Writes OUT/NAME.csv (one row
    /// per run: its parameters, the 1 -> 2 shift's phase times from the TCU and from the
    /// physics, peak jerk, motor energy and peak power, tie-up torque, top engine speed,
    /// pass/fail against the file's `pass:` bounds) and OUT/NAME.png (the summary against
    /// the first parameter). A failing run does not stop the sweep: each is listed at the
    /// end with its parameters and the command that replays it alone as a candump log.
    /// Exit status 0 when every run passed, 1 when any failed, 2 for a bad file.
    Sweep {
        /// The sweep file (YAML).
        file: PathBuf,
        /// Folder for the CSV and the PNG (created if missing).
        #[arg(long, default_value = "out/sweep")]
        out: PathBuf,
        /// Runs at once [threads]; 0: one per core.
        #[arg(long, default_value_t = 0)]
        jobs: usize,
        /// Only this part of the sweep: runs I, I+N, I+2N, ... (0 <= I < N). Each shard
        /// writes OUT/NAME.shard-I-of-N.csv; `dct-sim merge` joins them.
        #[arg(long, value_name = "I/N")]
        shard: Option<dct_sim::sweep::Shard>,
        /// Replay run K alone: its candump log to --log, its row to standard output.
        #[arg(long, value_name = "K", requires = "log")]
        run: Option<usize>,
        /// With --run: where to write the run's candump log.
        #[arg(long, value_name = "LOG")]
        log: Option<PathBuf>,
        /// No progress bar (it is also off when standard error is not a terminal).
        #[arg(long)]
        quiet: bool,
    },
    /// Joins shard CSVs of one sweep (`dct-sim sweep --shard`) into the CSV the unsharded
    /// sweep writes, row for row, and draws its PNG. A run given twice or missing, or
    /// shards of different sweeps (their headers differ), is an error (exit status 2).
    Merge {
        /// The merged CSV (its PNG goes next to it, .png for .csv).
        #[arg(long)]
        out: PathBuf,
        /// The shards' CSVs, in any order.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
    },
    /// Shift phases, peak comfort-filtered jerk and message periods of a candump log, as
    /// the JSON object of `python -m dct_tools.analysis LOG --json` (same fields and
    /// definitions; tools/dct_tools/analysis.py documents them). Bad lines are warned
    /// about and skipped. Exit status 2 if the log cannot be read.
    Analyse {
        /// candump -l log file.
        log: PathBuf,
        /// Time reference: the first frame, or the first DRV_Inputs frame.
        #[arg(long, value_enum, default_value_t = T0::FirstFrame)]
        t0: T0,
        /// Seconds ignored at the start of each message's stream for the periods.
        #[arg(long, default_value_t = 0.0, value_name = "S")]
        skip_start: f64,
        /// Corner frequency of the jerk filter [Hz].
        #[arg(long, default_value_t = dct_sim::analysis::JERK_FC_HZ, value_name = "HZ")]
        jerk_fc: f64,
        /// Only use frames of this CAN channel (default: all).
        #[arg(long)]
        channel: Option<String>,
        /// Print the figures as JSON (the only output format).
        #[arg(long)]
        json: bool,
    },
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum T0 {
    FirstFrame,
    FirstDrv,
}

fn pedal(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("'{s}' is not a number"))?;
    if (0.0..=100.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} is outside 0..100 %"))
    }
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    if let Some(Cmd::Analyse {
        log,
        t0,
        skip_start,
        jerk_fc,
        channel,
        json: _,
    }) = &args.cmd
    {
        let opts = dct_sim::analysis::Options {
            t0: match t0 {
                T0::FirstFrame => dct_sim::analysis::T0::FirstFrame,
                T0::FirstDrv => dct_sim::analysis::T0::FirstDrv,
            },
            skip_start_s: *skip_start,
            jerk_fc_hz: *jerk_fc,
        };
        std::process::exit(analyse(log, channel.as_deref(), &opts));
    }
    sweep_or_merge(&args.cmd);
    if let Some(Cmd::Serve {
        out,
        iface,
        clutch_wear,
    }) = &args.cmd
    {
        return serve(args.model, out.as_deref(), iface, *clutch_wear);
    }
    if let Some(Cmd::Scenario { file, out, iface }) = &args.cmd {
        let sc = match dct_sim::scenario::Scenario::load(file) {
            Ok(sc) => sc,
            Err(e) => {
                eprintln!("dct-sim: {e}");
                std::process::exit(2);
            }
        };
        if sc.duration_s > 3600.0 {
            // As --duration: a typo in a file should not run for days.
            eprintln!(
                "dct-sim: {}: duration {} s is over 3600 s",
                sc.label, sc.duration_s
            );
            std::process::exit(2);
        }
        let log = LogWriter::new(BufWriter::new(create(out)?), iface);
        let variant = dct_actuator::Variant::ForceAided;
        let line = match args.model {
            Model::Paper => play(
                &sc,
                log,
                // The `tcu` binary's calibration: the same run as on vcan0.
                dct_tcu::Tcu::new(dct_tcu::strategy::Calibration::force_aided()),
                dct_plant::force_aided::paper_plant(variant),
            ),
            Model::Simple => play(
                &sc,
                log,
                dct_tcu::Tcu::default(),
                dct_plant::SimplePlant::simple(),
            ),
        }?;
        if out.as_os_str() == "-" {
            eprintln!("{line}"); // standard output carries the log
        } else {
            println!("{line} -> {}", out.display());
        }
        return Ok(());
    }
    if !(args.duration > 0.0 && args.duration <= 3600.0) {
        anyhow::bail!("--duration must be in (0, 3600] s, got {}", args.duration);
    }
    let log = LogWriter::new(BufWriter::new(create(&args.out)?), &args.iface);
    let variant = dct_actuator::Variant::ForceAided;
    match args.model {
        Model::Paper => simulate(
            &args,
            log,
            dct_tcu::Tcu::new(dct_sim::paper::paper_calibration(variant)),
            dct_plant::force_aided::paper_plant(variant),
        ),
        Model::Simple => simulate(
            &args,
            log,
            dct_tcu::Tcu::default(),
            dct_plant::SimplePlant::simple(),
        ),
    }
}

/// `dct-sim sweep` and `dct-sim merge` run to their exit status; other commands return.
fn sweep_or_merge(cmd: &Option<Cmd>) {
    if let Some(Cmd::Sweep {
        file,
        out,
        jobs,
        shard,
        run,
        log,
        quiet,
    }) = cmd
    {
        let opts = sweep_cli::Options {
            out: out.clone(),
            jobs: *jobs,
            shard: shard.unwrap_or(dct_sim::sweep::Shard::ALL),
            quiet: *quiet,
        };
        std::process::exit(sweep_cli::main(file, &opts, run.zip(log.clone())));
    }
    if let Some(Cmd::Merge { out, shards }) = cmd {
        std::process::exit(sweep_cli::merge(out, shards));
    }
}

/// `dct-sim serve`: the protocol on standard input and output until its end.
fn serve(
    model: Model,
    out: Option<&Path>,
    iface: &str,
    clutch_wear: [f64; 2],
) -> anyhow::Result<()> {
    if matches!(model, Model::Simple) {
        anyhow::bail!("serve runs the paper models only (--model paper)");
    }
    let variant = dct_actuator::Variant::ForceAided;
    let condition = clutch_wear.map(|wear_mm| dct_plant::force_aided::Condition {
        wear_mm,
        ..Default::default()
    });
    let vehicle = dct_vehicle::Vehicle::builtin();
    let mut tcu = dct_tcu::Tcu::new(dct_tcu::strategy::Calibration::force_aided());
    let mut plant = dct_sim::serve::Restartable::started(
        || dct_plant::force_aided::paper_plant_in(&vehicle, variant, condition),
        Duration::ZERO,
    );
    if let Some(p) = plant.node().filter(|_| clutch_wear != [0.0; 2]) {
        // As `plant` says it.
        let line = dct_plant::force_aided::plates_touch_line(p, clutch_wear);
        eprintln!("dct-sim serve: {line}");
    }
    let mut log = match out {
        Some(p) => Some(LogWriter::new(BufWriter::new(create(p)?), iface)),
        None => None,
    };
    let served = dct_sim::serve::serve(
        std::io::stdin().lock(),
        std::io::stdout().lock(),
        iface,
        &mut tcu,
        &mut plant,
        |t, f| log.as_mut().map_or(Ok(()), |l| l.write(t, f)),
    )
    .context("serving the lockstep protocol")?;
    if let Some(l) = &mut log {
        l.flush().context("writing the log")?;
    }
    eprintln!(
        "dct-sim serve: {:.2} s of virtual time, {} frames in, {} out, {} bad lines",
        served.end.as_secs_f64(),
        served.frames_in,
        served.frames_out,
        served.errors
    );
    Ok(())
}

/// `dct-sim analyse`: prints the figures; the exit status.
fn analyse(log: &Path, channel: Option<&str>, opts: &dct_sim::analysis::Options) -> i32 {
    let file = match std::fs::File::open(log) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("dct-sim analyse: cannot read {}: {e}", log.display());
            return 2;
        }
    };
    let name = log.display().to_string();
    let mut frames = Vec::new();
    for rec in dct_io::candump::LogReader::new(std::io::BufReader::new(file), &name) {
        match rec {
            // As dct_tools.candump: a bad line is reported and the rest still read.
            Err(e) => eprintln!("warning: {e}"),
            Ok(r) if channel.is_none_or(|c| c == r.iface) => frames.push((r.t, r.frame)),
            Ok(_) => {}
        }
    }
    let mut fig = dct_sim::analysis::figures(&frames, opts);
    fig.log = Some(name);
    match serde_json::to_string_pretty(&fig) {
        Ok(text) => {
            println!("{text}");
            0
        }
        Err(e) => {
            eprintln!("dct-sim analyse: {e}");
            2
        }
    }
}

/// The log's destination: a file, or standard output for "-".
fn create(path: &Path) -> anyhow::Result<Box<dyn std::io::Write>> {
    if path.as_os_str() == "-" {
        return Ok(Box::new(std::io::stdout().lock()));
    }
    let f =
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    Ok(Box::new(f))
}

/// `dct-sim scenario`: runs the scenario to its final frame, writes the log and
/// returns the one-line summary (gears as `dct-report` merges them, N left out).
fn play<A, D, W>(
    sc: &dct_sim::scenario::Scenario,
    mut log: LogWriter<W>,
    mut tcu: dct_tcu::Tcu,
    mut plant: dct_plant::Plant<A, D>,
) -> anyhow::Result<String>
where
    A: dct_plant::model::ClutchActuator,
    D: dct_plant::model::Driveline,
    W: std::io::Write,
{
    let mut err = None;
    let mut gears: Vec<u8> = Vec::new();
    let mut faults = 0u64;
    let end = sc.end();
    dct_sim::run_scenario(sc.clone(), &mut tcu, &mut plant, end, |t, f| {
        if err.is_none() {
            if let Err(e) = log.write(t, f) {
                err = Some(e);
            }
        }
        if let Ok(dct_dbc::Messages::TcuStatus(s)) =
            dct_dbc::decode(embedded_can::Frame::id(f), embedded_can::Frame::data(f))
        {
            let g = s.tcu_gear_actual_raw_val();
            if g != u8::from(dct_dbc::TcuStatusTcuGearActual::None) && gears.last() != Some(&g) {
                gears.push(g);
            }
            faults += u64::from(s.tcu_fault_active());
        }
    })?;
    if let Some(e) = err {
        return Err(e).context("writing the log");
    }
    log.flush().context("writing the log")?;
    let d = plant.driveline();
    let gears: Vec<String> = gears.iter().map(u8::to_string).collect();
    Ok(format!(
        "dct-sim: {}: {:.2} s of virtual time, {} frames; gears {}; {faults} TCU_Status frames with a fault; end: {:.1} km/h, engine {:.0} rpm",
        sc.name,
        end.as_secs_f64(),
        log.frames(),
        gears.join(" "),
        d.vehicle_kmh,
        d.engine_rpm,
    ))
}

fn simulate<A, D, W>(
    args: &Args,
    mut log: LogWriter<W>,
    mut tcu: dct_tcu::Tcu,
    mut plant: dct_plant::Plant<A, D>,
) -> anyhow::Result<()>
where
    A: dct_plant::model::ClutchActuator,
    D: dct_plant::model::Driveline,
    W: std::io::Write,
{
    let mut err = None;
    let mut phases = Vec::new();
    let mut last_phase = (0u8, 0u8, 0u8);
    dct_sim::run_scenario(
        dct_sim::DriverScript::upshift(args.throttle),
        &mut tcu,
        &mut plant,
        Duration::from_secs_f64(args.duration),
        |t, f| {
            if err.is_none() {
                if let Err(e) = log.write(t, f) {
                    err = Some(e);
                }
            }
            if let Ok(dct_dbc::Messages::TcuStatus(s)) =
                dct_dbc::decode(embedded_can::Frame::id(f), embedded_can::Frame::data(f))
            {
                let p = (
                    s.tcu_gear_actual_raw_val(),
                    s.tcu_gear_target_raw_val(),
                    s.tcu_shift_phase_raw_val(),
                );
                if p != last_phase {
                    phases.push((t, p));
                    last_phase = p;
                }
            }
        },
    )?;
    if let Some(e) = err {
        return Err(e).context("writing the log");
    }
    log.flush().context("writing the log")?;
    // Phase names from the DBC's value table, as the TCU's events name them.
    let phase_signal = dct_dbc::MessageSpec::by_id(dct_dbc::TcuStatus::RAW_ID)
        .and_then(|m| m.signal("TCU_ShiftPhase"));
    let name = |p: u8| phase_signal.and_then(|s| s.choice_name(i64::from(p)));
    for (t, (a, g, p)) in &phases {
        eprintln!(
            "t={:7.3} s  gear {a} -> {g}  phase {}",
            t.as_secs_f64(),
            name(*p).unwrap_or("?")
        );
    }
    let d = plant.driveline();
    eprintln!(
        "{} frames in {:.1} s of virtual time; end: {:.1} km/h, engine {:.0} rpm; log: {}",
        log.frames(),
        args.duration,
        d.vehicle_kmh,
        d.engine_rpm,
        args.out.display()
    );
    Ok(())
}
