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
    /// Lining wear of the paper model's clutches [mm of piston travel]: one value for
    /// both, or ODD,EVEN. Worn linings leave more clearance, so each kiss point moves
    /// later by about 25 rad of motor angle per mm (0.04 mm: 1.0 rad); the TCU finds
    /// it again with UDS 0x31 LearnKissPoints. 0 to 0.15 mm, the range that routine
    /// searches. With wear, the plant prints where the plates touch at start-up.
    #[arg(long, value_name = "MM[,MM]", value_parser = dct_plant::force_aided::parse_wear, default_value = "0")]
    clutch_wear: [f64; 2],
    /// A fault of the paper model: actuator 1 or 2's ball screw is seized (its slider's
    /// friction is 20 kN), so its motor stalls at the current limit and its clutch
    /// does not move; UDS 0x31 ActuatorSelfTest finds it. Repeat for both.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u8).range(1..=2))]
    seized_actuator: Vec<u8>,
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
            let condition = [0, 1].map(|k| dct_plant::force_aided::Condition {
                wear_mm: args.clutch_wear[k],
                seized: args.seized_actuator.contains(&(k as u8 + 1)),
            });
            let plant = dct_plant::force_aided::paper_plant_in(&vehicle, variant, condition);
            if args.clutch_wear != [0.0; 2] {
                let line = dct_plant::force_aided::plates_touch_line(&plant, args.clutch_wear);
                eprintln!("plant: {line}");
            }
            match std::env::var_os(dct_nodes::test_fault::ENV) {
                None => dct_io::shell::serve("plant", iface, plant, clock, events),
                Some(file) => match dct_nodes::test_fault::this_run_drops(file.as_ref()) {
                    Ok((drops, n)) => {
                        eprintln!(
                            "plant: WARNING: {} is set (a test-only fault): start {n}, {}",
                            dct_nodes::test_fault::ENV,
                            if drops {
                                "this run goes silent for 200 ms at 5 s"
                            } else {
                                "this run is healthy"
                            }
                        );
                        if drops {
                            let silenced = dct_nodes::test_fault::Silenced::new(plant);
                            dct_io::shell::serve("plant", iface, silenced, clock, events)
                        } else {
                            dct_io::shell::serve("plant", iface, plant, clock, events)
                        }
                    }
                    Err(e) => {
                        eprintln!("plant: {}: {e}", dct_nodes::test_fault::ENV);
                        ExitCode::from(2)
                    }
                },
            }
        }
        Model::Simple if args.clutch_wear != [0.0; 2] || !args.seized_actuator.is_empty() => {
            eprintln!(
                "plant: --clutch-wear and --seized-actuator need --model paper (the simple actuator has no linings or screw)"
            );
            ExitCode::from(2)
        }
        Model::Simple => {
            let plant = dct_plant::SimplePlant::simple_for(&vehicle);
            dct_io::shell::serve("plant", iface, plant, clock, events)
        }
    }
}
