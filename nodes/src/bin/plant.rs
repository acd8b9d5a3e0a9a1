//! `plant`: the plant core on a SocketCAN interface, in real time. (The paper's
//! actuator figures: `dct-paper actuator`.)
use clap::{Parser, ValueEnum};
use std::path::PathBuf;
use std::process::ExitCode;

/// The simulated clutch actuators, engine and dual-clutch driveline.
///
/// Reads TCU_ClutchCmd, TCU_GearCmd, TCU_Status (the engine
/// torque limit) and DRV_Inputs, integrates the physics at a 1 ms step, and sends
/// ACT1_Status, ACT2_Status, ACT_Power, ENG_Status, DCT_Status and PLANT_Diag at their
/// DBC cycle times. Logs go to standard error,
/// filtered by RUST_LOG. SIGINT or SIGTERM stop it cleanly.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    /// SocketCAN interface to use (vcan0 for a virtual bus, can0 on a bench).
    #[arg(long, default_value = "vcan0")]
    iface: String,
    /// Physics: the paper's (two force-aided lever actuators, 4-DOF driveline) or the
    /// simple first-order models (run `tcu --actuator` to match).
    #[arg(long, value_enum, default_value_t = Model::Paper)]
    model: Model,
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
enum Model {
    /// Force-aided lever actuators and the 4-DOF driveline (`tcu --actuator force-aided`).
    Paper,
    /// First-order actuators and a rigid driveline (`tcu --actuator simple`).
    Simple,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let clock = || {
        dct_io::lockstep::clock(
            matches!(args.clock, ClockArg::Lockstep),
            dct_io::lockstep::Participant::Plant,
        )
    };
    let events = match dct_io::shell::EventSink::new("plant", args.events.as_deref()) {
        Ok(e) => e,
        Err(e) => {
            eprintln!("plant: {e}");
            return ExitCode::from(2);
        }
    };
    let vehicle = match dct_nodes::load_vehicle(args.vehicle.as_deref()) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("plant: {e}");
            return ExitCode::from(2);
        }
    };
    match args.model {
        Model::Paper => dct_io::shell::serve(
            "plant",
            &args.iface,
            dct_plant::force_aided::paper_plant_for(&vehicle, dct_actuator::Variant::ForceAided),
            clock(),
            events,
        ),
        Model::Simple => dct_io::shell::serve(
            "plant",
            &args.iface,
            dct_plant::SimplePlant::simple_for(&vehicle),
            clock(),
            events,
        ),
    }
}
