//! `tcu`: the TCU core on a SocketCAN interface, in real time or lockstep time.
use clap::{Parser, ValueEnum};
use dct_tcu::schedule::Schedule;
use dct_tcu::strategy::Calibration;
use dct_vehicle::ActuatorKind;
use std::path::PathBuf;
use std::process::ExitCode;

/// The dual-clutch transmission control unit emulator.
///
/// Reads DRV_Inputs and the plant's ACT1/ACT2/ENG/DCT status frames, runs the shift
/// strategy every TCU_ClutchCmd cycle, and sends TCU_ClutchCmd, TCU_GearCmd,
/// TCU_Status and TCU_Diag at their DBC cycle times. Logs go to standard error,
/// filtered by RUST_LOG (for example RUST_LOG=debug). SIGINT or SIGTERM stop it cleanly.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    /// SocketCAN interface to use (vcan0 for a virtual bus, can0 on a bench).
    #[arg(long, default_value = "vcan0")]
    iface: String,
    /// Which clutch actuators the plant has: the calibration of the fill, the release
    /// and the kiss point follows them (run `plant --model` to match).
    #[arg(long, value_enum, default_value_t = Actuator::ForceAided)]
    actuator: Actuator,
    /// Shift schedule (TOML, the layout of tcu/config/shift_schedule.toml); default:
    /// the compiled-in copy of that file.
    #[arg(long)]
    schedule: Option<PathBuf>,
    /// Realtime: the wall clock. Lockstep: virtual time, advanced by the driver's
    /// SIM_Step frames (`dct-replay --clock lockstep`); nothing happens between steps.
    #[arg(long, value_enum, default_value_t = ClockArg::Realtime)]
    clock: ClockArg,
    /// Also append every event (link established or lost, DTC raised or healed, phase
    /// change, refused request, E2E drop) to FILE as JSON lines: `node`, `t` (node time
    /// [s]), `wall` (Unix time [s]), `event` and its fields. They are logged either way.
    #[arg(long, value_name = "FILE")]
    events: Option<PathBuf>,
    /// Vehicle profile (TOML, the layout of vehicle/dct250.toml): gear ratios, final
    /// drives, clutches, kiss points. Give `tcu` and `plant` the same file; default: the
    /// compiled-in copy of that file.
    #[arg(long, value_name = "FILE")]
    vehicle: Option<PathBuf>,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ClockArg {
    Realtime,
    Lockstep,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Actuator {
    /// The paper's force-aided lever actuators (`plant --model paper`).
    ForceAided,
    /// The plant's simple first-order actuators (`plant --model simple`).
    Simple,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let vehicle = match dct_nodes::load_vehicle(args.vehicle.as_deref()) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("tcu: {e}");
            return ExitCode::from(2);
        }
    };
    let kind = match args.actuator {
        Actuator::ForceAided => ActuatorKind::ForceAided,
        Actuator::Simple => ActuatorKind::Simple,
    };
    let mut cal = Calibration::for_vehicle(&vehicle, kind);
    if let Some(path) = &args.schedule {
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("tcu: cannot read the schedule {}: {e}", path.display());
                return ExitCode::from(2);
            }
        };
        match Schedule::from_toml(&text) {
            Ok(s) => cal.schedule = s,
            Err(e) => {
                eprintln!("tcu: bad schedule {}: {e}", path.display());
                return ExitCode::from(2);
            }
        }
    }
    let clock = dct_io::lockstep::clock(
        matches!(args.clock, ClockArg::Lockstep),
        dct_io::lockstep::Participant::Tcu,
    );
    let events = match dct_io::shell::EventSink::new("tcu", args.events.as_deref()) {
        Ok(e) => e,
        Err(e) => {
            eprintln!("tcu: {e}");
            return ExitCode::from(2);
        }
    };
    dct_io::shell::serve("tcu", &args.iface, dct_tcu::Tcu::new(cal), clock, events)
}
