//! `plant`: the plant core on a SocketCAN interface, in real time.
use clap::Parser;

/// The simulated clutch actuators, engine and dual-clutch driveline.
///
/// Reads TCU_ClutchCmd, TCU_GearCmd and DRV_Inputs, integrates the physics at a 1 ms
/// step, and sends ACT1_Status, ACT2_Status, ENG_Status and DCT_Status at their DBC
/// cycle times. This version uses deliberately simple models (see plant/src/simple.rs).
/// Logs go to standard error, filtered by RUST_LOG. SIGINT or SIGTERM stop it cleanly.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    /// SocketCAN interface to use (vcan0 for a virtual bus, can0 on a bench).
    #[arg(long, default_value = "vcan0")]
    iface: String,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    dct_bus::shell::serve("plant", &args.iface, dct_plant::SimplePlant::simple())
}
