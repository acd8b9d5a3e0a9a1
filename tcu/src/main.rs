//! `tcu`: the TCU core on a SocketCAN interface, in real time.
use clap::Parser;

/// The dual-clutch transmission control unit emulator.
///
/// Reads DRV_Inputs and the plant's ACT1/ACT2/ENG/DCT status frames, runs the shift
/// strategy every TCU_ClutchCmd cycle, and sends TCU_ClutchCmd, TCU_GearCmd and
/// TCU_Status at their DBC cycle times. Logs go to standard error, filtered by
/// RUST_LOG (for example RUST_LOG=debug). SIGINT or SIGTERM stop it cleanly.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    /// SocketCAN interface to use (vcan0 for a virtual bus, can0 on a bench).
    #[arg(long, default_value = "vcan0")]
    iface: String,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    dct_bus::shell::serve("tcu", &args.iface, dct_tcu::Tcu::default())
}
