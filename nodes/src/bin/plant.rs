//! `plant`: the plant core on a SocketCAN interface or a udp_multicast bus, in real
//! time or lockstep time.
//! (The paper's actuator figures: `dct-paper actuator`.)
use clap::{Parser, ValueEnum};
use dct_io::lockstep::Participant;
use dct_nodes::NodeArgs;
use std::process::ExitCode;

/// The simulated clutch actuators, engine and dual-clutch driveline.
///
/// Reads TCU_ClutchCmd, TCU_GearCmd, TCU_Status (the engine torque limit) and
/// DRV_Inputs, integrates the physics at a 1 ms step, and sends ACT1_Status,
/// ACT2_Status, ACT_Power, ENG_Status, DCT_Status and PLANT_Diag at their DBC cycle
/// times. Logs go to standard error, filtered by RUST_LOG. SIGINT or SIGTERM stop it
/// cleanly.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    #[command(flatten)]
    node: NodeArgs,
    /// Physics: the paper's (two force-aided lever actuators, 4-DOF driveline) or the
    /// simple first-order models (run `tcu --actuator` to match).
    #[arg(long, value_enum, default_value_t = Model::Paper)]
    model: Model,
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
    let (events, vehicle) = match (args.node.events("plant"), args.node.vehicle("plant")) {
        (Ok(e), Ok(v)) => (e, v),
        (Err(code), _) | (_, Err(code)) => return code,
    };
    let clock = args.node.clock(Participant::Plant);
    let iface = &args.node.iface;
    match args.model {
        Model::Paper => {
            let variant = dct_actuator::Variant::ForceAided;
            let plant = dct_plant::force_aided::paper_plant_for(&vehicle, variant);
            dct_io::shell::serve("plant", iface, plant, clock, events)
        }
        Model::Simple => {
            let plant = dct_plant::SimplePlant::simple_for(&vehicle);
            dct_io::shell::serve("plant", iface, plant, clock, events)
        }
    }
}
