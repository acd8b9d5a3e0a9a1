//! `tcu`: the TCU core on a SocketCAN interface or a udp_multicast bus, in real time
//! or lockstep time.
use clap::{Parser, ValueEnum};
use dct_dbc::{DiagTcuPhysReq, DiagTcuPhysResp};
use dct_io::lockstep::Participant;
use dct_nodes::kernel_diag::{Diagnosable, KernelDiag};
use dct_nodes::NodeArgs;
use dct_tcu::schedule::Schedule;
use dct_tcu::strategy::Calibration;
use dct_vehicle::ActuatorKind;
use std::path::PathBuf;
use std::process::ExitCode;

/// The dual-clutch transmission control unit emulator.
///
/// Reads DRV_Inputs and the plant's ACT1/ACT2/ENG/DCT status frames, runs the shift
/// strategy every TCU_ClutchCmd cycle, and sends TCU_ClutchCmd, TCU_GearCmd,
/// TCU_Status and TCU_Diag at their DBC cycle times. It answers a UDS diagnostic
/// tester over ISO-TP on DIAG_TcuPhysReq/DIAG_FunctionalReq (0x7E1/0x7DF, response
/// 0x7E9), as uds/diagnostics.toml describes (dct-diag, udsoncan, isotpsend).
/// Logs go to standard error,
/// filtered by RUST_LOG (for example RUST_LOG=debug). SIGINT or SIGTERM stop it cleanly.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    #[command(flatten)]
    node: NodeArgs,
    /// Which clutch actuators the plant has: the calibration of the fill, the release
    /// and the kiss point follows them (run `plant --model` to match).
    #[arg(long, value_enum, default_value_t = Actuator::ForceAided)]
    actuator: Actuator,
    /// Shift schedule (TOML, the layout of tcu/config/shift_schedule.toml); default:
    /// the compiled-in copy of that file.
    #[arg(long)]
    schedule: Option<PathBuf>,
    /// Non-volatile memory file: the VIN (UDS 0x2E) and the fault memory (stored DTCs,
    /// their occurrence counters and snapshots) are read from it at start and written
    /// to it (atomically) whenever they change, so they survive a restart or a kill -9.
    /// Created if missing; an unreadable one gives defaults, a warning and DTC
    /// NvmCorrupt (0x0603). Default: none, nothing is kept.
    #[arg(long, value_name = "FILE")]
    nvm: Option<PathBuf>,
    /// Which ISO-TP carries the physically addressed diagnostics. kernel: the Linux
    /// kernel's (module can-isotp; `sudo modprobe can-isotp`), a SocketCAN interface
    /// in real time only. own: the TCU's own sans-IO ISO-TP on raw frames, as on a
    /// udp_multicast bus and in lockstep time (reproducible there). auto: kernel on a
    /// SocketCAN interface in real time when the module is there, else own (said at
    /// start). Functional requests are single frames, always taken raw.
    #[arg(long, value_enum, default_value_t = IsoTp::Auto)]
    isotp: IsoTp,
}

#[derive(Debug, Clone, Copy, PartialEq, ValueEnum)]
enum IsoTp {
    Auto,
    Kernel,
    Own,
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
    let vehicle = match args.node.vehicle("tcu") {
        Ok(v) => v,
        Err(code) => return code,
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
    let events = match args.node.events("tcu") {
        Ok(e) => e,
        Err(code) => return code,
    };
    let clock = args.node.clock(Participant::Tcu);
    let iface = args.node.iface.clone();
    let socketcan_realtime = dct_io::udp_multicast::Endpoint::from_iface(&iface).is_none()
        && matches!(args.node.clock, dct_nodes::ClockArg::Realtime);
    if args.isotp == IsoTp::Kernel && !socketcan_realtime {
        eprintln!("tcu: --isotp kernel needs a SocketCAN interface in real time (on '{iface}' it is the TCU's own ISO-TP: --isotp own or auto)");
        return ExitCode::from(2);
    }
    let tcu = dct_tcu::Tcu::new(cal);
    let Some(path) = args.nvm else {
        return serve(tcu, &iface, clock, events, args.isotp);
    };
    // Before the file is read, so that its warnings are logged.
    dct_io::shell::init_logging();
    match dct_nodes::nvm::PersistedTcu::open(tcu, path) {
        Ok(tcu) => serve(tcu, &iface, clock, events, args.isotp),
        Err(e) => {
            eprintln!("tcu: {e}");
            ExitCode::from(2)
        }
    }
}

/// Serves `tcu`, its diagnostics on the ISO-TP `isotp` asks for.
fn serve<N: dct_core::Node + Diagnosable>(
    tcu: N,
    iface: &str,
    clock: dct_io::shell::Clock,
    events: dct_io::shell::EventSink,
    isotp: IsoTp,
) -> ExitCode {
    let (req, resp) = (DiagTcuPhysReq::RAW_ID, DiagTcuPhysResp::RAW_ID);
    let own = move || {
        tracing::info!("diagnostics on the TCU's own ISO-TP: 0x{req:03X} -> 0x{resp:03X}");
    };
    dct_io::shell::serve_with("tcu", iface, tcu, clock, events, |tcu: &mut N| {
        if isotp == IsoTp::Own {
            own();
            return Ok(None);
        }
        match KernelDiag::open(tcu, iface, req, resp) {
            Ok(side) => {
                tracing::info!("diagnostics on the kernel's ISO-TP (can-isotp) on {iface}: 0x{req:03X} -> 0x{resp:03X}");
                Ok(Some(side))
            }
            Err(e) if isotp == IsoTp::Auto => {
                tracing::warn!("{e}: the TCU's own ISO-TP instead");
                own();
                Ok(None)
            }
            Err(e) => Err(e.to_string()),
        }
    })
}
