//! The shell of a node binary: logging, signals, and serving a node on an interface.
use crate::run::{lockstep, realtime, LockstepProtocol};
use crate::Node;

/// Completes at SIGINT or SIGTERM, so a binary can stop cleanly (flush, log stats).
pub async fn shutdown_signal() {
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(e) => {
                tracing::warn!("cannot watch SIGTERM ({e}); only SIGINT stops this process");
                std::future::pending::<()>().await
            }
        }
    };
    tokio::select! {
        _ = tokio::signal::ctrl_c() => tracing::info!("SIGINT: stopping"),
        _ = term => tracing::info!("SIGTERM: stopping"),
    }
}

/// Logs to standard error, filtered by `RUST_LOG` (default `info`).
pub fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    // Colours only for a person at a terminal, not in log files.
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(ansi)
        .try_init();
}

/// Which clock drives a node binary.
pub enum Clock {
    /// The wall clock (the default).
    Realtime,
    /// Virtual time, stepped by the driver over the bus ([`lockstep`]).
    Lockstep(LockstepProtocol),
}

/// The whole life of a node binary on a SocketCAN interface: open it (or explain why
/// not), run in real time until SIGINT/SIGTERM, log what happened.
#[cfg(feature = "socketcan")]
pub fn serve<N: Node>(
    name: &str,
    iface: &str,
    mut node: N,
    clock: Clock,
) -> std::process::ExitCode {
    init_logging();
    let rt = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("{name}: cannot start the runtime: {e}");
            return std::process::ExitCode::from(1);
        }
    };
    rt.block_on(async {
        let mut transport = match crate::socketcan::SocketCanTransport::open(iface) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("{name}: {e}");
                return std::process::ExitCode::from(2);
            }
        };
        let stats = match &clock {
            Clock::Realtime => {
                tracing::info!("{name} running on {iface}");
                realtime(&mut node, &mut transport, shutdown_signal()).await
            }
            Clock::Lockstep(p) => {
                tracing::info!("{name} running on {iface} in lockstep time (waiting for SIM_Step)");
                lockstep(&mut node, &mut transport, p, shutdown_signal()).await
            }
        };
        tracing::info!(
            received = stats.received,
            sent = stats.sent,
            send_errors = stats.send_errors,
            receive_errors = stats.receive_errors,
            max_lateness_us = stats.max_lateness.as_micros() as u64,
            error_frames = transport.error_frames(),
            "{name} stopped"
        );
        std::process::ExitCode::SUCCESS
    })
}
