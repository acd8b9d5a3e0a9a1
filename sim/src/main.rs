//! `dct-sim`: the 1 -> 2 upshift at a given throttle, in one process and in virtual
//! time, written as a candump log. (The paper's Figures 21 and 22 from the same closed
//! loop: `dct-paper shift`.)
use anyhow::Context;
use clap::{Parser, ValueEnum};
use dct_io::candump::LogWriter;
use std::io::BufWriter;
use std::path::PathBuf;
use std::time::Duration;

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
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Model {
    /// Force-aided lever actuators and the 4-DOF driveline.
    Paper,
    /// First-order actuators and a rigid driveline.
    Simple,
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
    if !(args.duration > 0.0 && args.duration <= 3600.0) {
        anyhow::bail!("--duration must be in (0, 3600] s, got {}", args.duration);
    }
    let out: Box<dyn std::io::Write> = if args.out.as_os_str() == "-" {
        Box::new(std::io::stdout().lock())
    } else {
        Box::new(
            std::fs::File::create(&args.out)
                .with_context(|| format!("cannot create {}", args.out.display()))?,
        )
    };
    let log = LogWriter::new(BufWriter::new(out), &args.iface);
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
    let names = ["Idle", "Fill", "Torque", "Inertia", "End"];
    for (t, (a, g, p)) in &phases {
        eprintln!(
            "t={:7.3} s  gear {a} -> {g}  phase {}",
            t.as_secs_f64(),
            names.get(usize::from(*p)).unwrap_or(&"?")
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
