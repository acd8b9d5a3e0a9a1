//! The shell of a node binary: logging, signals, events, and serving a node on an
//! interface.
use crate::run::{lockstep, realtime, realtime_with, LockstepProtocol, NoSide, Side, Timer};
use crate::Node;
use dct_core::{Event, EventKind};
use std::io::Write;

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

/// Logs one event of node `name` on standard error (faults as warnings).
pub fn log_event(name: &str, e: &Event) {
    let t = e.at.as_secs_f64();
    match &e.kind {
        EventKind::LinkEstablished { message } => tracing::info!(t, "{message} received"),
        EventKind::LossDetected {
            message,
            timeout,
            reaction,
        } => tracing::warn!(
            t,
            "{message} lost (no valid frame for {timeout:?}): {reaction}"
        ),
        EventKind::LossHealed { message, reaction } => {
            tracing::info!(t, "{message} back: {reaction}")
        }
        EventKind::DtcRaised {
            code,
            occurrences,
            detail,
        } => tracing::warn!(
            t,
            dtc = format_args!("{code:#06X}"),
            occurrences,
            "DTC active: {detail}"
        ),
        EventKind::DtcHealed { code } => tracing::info!(
            t,
            dtc = format_args!("{code:#06X}"),
            "DTC healed (stays stored)"
        ),
        EventKind::PhaseChanged {
            gear_actual,
            gear_target,
            phase,
        } => tracing::info!(t, "gear {gear_actual} -> {gear_target}, phase {phase}"),
        EventKind::ShiftRefused { reason } => tracing::info!(t, "shift request refused: {reason}"),
        EventKind::LeverUnconfirmed { position } => tracing::warn!(
            t,
            "DRV_Selector {position} in one frame only (the next did not repeat it): not acted on"
        ),
        EventKind::ShiftRequestUnconfirmed { request } => tracing::warn!(
            t,
            "DRV_ShiftRequest {request} in one frame only (the next did not repeat it): not acted on"
        ),
        EventKind::SpeedImplausible { message, detail }
        | EventKind::ForceImplausible { message, detail } => {
            tracing::warn!(t, "{message} not acted on: {detail}")
        }
        EventKind::TorqueImplausible { detail } => {
            tracing::warn!(t, "ENG_Status not acted on: {detail}")
        }
        EventKind::ClampUnconfirmed { message, force_n } => tracing::warn!(
            t,
            "{message} clamping {force_n:.0} N on a clutch held open in one frame only (the next did not repeat it): not acted on"
        ),
        EventKind::E2eDropped { message, verdict } => {
            tracing::debug!(t, "{message} dropped by the E2E check: {verdict}")
        }
        EventKind::EncodeFailed { detail } => tracing::warn!(t, "{detail}"),
        EventKind::Overflow { dropped } => {
            tracing::warn!(t, "{name}: {dropped} events dropped (queue full)")
        }
        EventKind::EcuReset { kind, silence } => {
            tracing::info!(
                t,
                "ECUReset ({kind}): silent for {silence:?}, then restarted"
            )
        }
        other => tracing::info!(t, "{other:?}"),
    }
}

/// One event as a JSON object on one line: `node`, `t` (node time, s), `wall` (Unix
/// time, s, as the shell saw it: the axis of kernel timestamps in candump logs),
/// `event` (the kind's name) and the kind's fields.
pub fn event_json(node: &str, e: &Event, wall: f64) -> String {
    let mut o = serde_json::Map::new();
    o.insert("node".into(), node.into());
    o.insert("t".into(), e.at.as_secs_f64().into());
    o.insert("wall".into(), wall.into());
    o.insert("event".into(), e.kind.name().into());
    let mut put = |k: &str, v: serde_json::Value| {
        o.insert(k.into(), v);
    };
    match &e.kind {
        EventKind::LinkEstablished { message } => put("message", (*message).into()),
        EventKind::LossDetected {
            message,
            timeout,
            reaction,
        } => {
            put("message", (*message).into());
            put("timeout_ms", (timeout.as_secs_f64() * 1e3).into());
            put("reaction", (*reaction).into());
        }
        EventKind::LossHealed { message, reaction } => {
            put("message", (*message).into());
            put("reaction", (*reaction).into());
        }
        EventKind::DtcRaised {
            code,
            occurrences,
            detail,
        } => {
            put("code", (*code).into());
            put("occurrences", (*occurrences).into());
            put("detail", detail.as_str().into());
        }
        EventKind::DtcHealed { code } => put("code", (*code).into()),
        EventKind::PhaseChanged {
            gear_actual,
            gear_target,
            phase,
        } => {
            put("gear_actual", (*gear_actual).into());
            put("gear_target", (*gear_target).into());
            put("phase", (*phase).into());
        }
        EventKind::ShiftRefused { reason } => put("reason", (*reason).into()),
        EventKind::LeverUnconfirmed { position } => put("position", (*position).into()),
        EventKind::ShiftRequestUnconfirmed { request } => put("request", (*request).into()),
        EventKind::SpeedImplausible { message, detail }
        | EventKind::ForceImplausible { message, detail } => {
            put("message", (*message).into());
            put("detail", detail.as_str().into());
        }
        EventKind::TorqueImplausible { detail } => {
            put("message", "ENG_Status".into());
            put("detail", detail.as_str().into());
        }
        EventKind::ClampUnconfirmed { message, force_n } => {
            put("message", (*message).into());
            put("force_n", (*force_n).into());
        }
        EventKind::E2eDropped { message, verdict } => {
            put("message", (*message).into());
            put("verdict", (*verdict).into());
        }
        EventKind::EncodeFailed { detail } => put("detail", detail.as_str().into()),
        EventKind::Overflow { dropped } => put("dropped", (*dropped).into()),
        EventKind::EcuReset { kind, silence } => {
            put("kind", (*kind).into());
            put("silence_ms", (silence.as_secs_f64() * 1e3).into());
        }
        other => put("debug", format!("{other:?}").into()),
    }
    serde_json::Value::Object(o).to_string()
}

/// Where a node binary's events go: always the log, and with `--events FILE` also a
/// JSON-lines file, appended to (a node restarted on the same file keeps what the
/// first run wrote) and written per event (a test reads it while the node runs, and a
/// `kill -9` loses nothing written before).
pub struct EventSink {
    node: String,
    file: Option<std::fs::File>,
    write_errors: u64,
}

impl EventSink {
    /// Opens `path` for appending (created if missing) if given; the error names the file.
    pub fn new(node: &str, path: Option<&std::path::Path>) -> Result<Self, String> {
        let file = match path {
            Some(p) => Some(
                std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(p)
                    .map_err(|e| format!("cannot open the events file {}: {e}", p.display()))?,
            ),
            None => None,
        };
        Ok(EventSink {
            node: node.to_string(),
            file,
            write_errors: 0,
        })
    }

    /// Logs `e` and writes it with `wall`, the instant the node raised it (see
    /// [`crate::run::realtime`]).
    pub fn emit(&mut self, e: Event, wall: std::time::SystemTime) {
        log_event(&self.node, &e);
        if let Some(f) = &mut self.file {
            let wall = wall
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0.0, |d| d.as_secs_f64());
            let line = event_json(&self.node, &e, wall) + "\n";
            if f.write_all(line.as_bytes()).is_err() {
                self.write_errors += 1;
                if self.write_errors == 1 {
                    tracing::warn!("cannot write the events file; events go to the log only");
                }
            }
        }
    }
}

/// Pins this process to the first CPU it may run on, and returns that CPU.
///
/// vcan (and loopback, which carries udp_multicast on one host) hands a frame to the
/// receivers through the sending CPU's backlog, so a process
/// the scheduler moves to another CPU between two sends can see the second frame
/// overtake the first (seen in CI: a node's acknowledgement before its own status
/// frame). On one CPU a sender's frames keep their order. Lockstep runs one node at a
/// time, so nodes sharing that CPU lose nothing; the first allowed CPU (not the current
/// one) puts every node and the driver, which pins itself the same way, on the same CPU.
#[cfg(any(feature = "socketcan", feature = "udp_multicast"))]
fn pin_to_one_cpu() -> Result<usize, String> {
    use nix::sched::{sched_getaffinity, sched_setaffinity, CpuSet};
    use nix::unistd::Pid;
    let allowed = sched_getaffinity(Pid::from_raw(0)).map_err(|e| e.to_string())?;
    let cpu = (0..CpuSet::count())
        .find(|&c| allowed.is_set(c).unwrap_or(false))
        .ok_or("no CPU in this process's affinity mask")?;
    let mut one = CpuSet::new();
    one.set(cpu).map_err(|e| e.to_string())?;
    sched_setaffinity(Pid::from_raw(0), &one).map_err(|e| e.to_string())?;
    Ok(cpu)
}

/// Keeps the kernel's memory management out of the node's cycles:
/// - locks the pages mapped now (the binary's code above all), so that no cycle waits
///   for a page read from disk: in the VM, where the binary is on a 9p share, the TCU's
///   first run of a shift phase's code took a major page fault and sent its frames
///   1.7 ms late (tools/bench-periods counts the faults). `MCL_CURRENT` only: with
///   `MCL_FUTURE` a later allocation beyond `RLIMIT_MEMLOCK` would fail, not just fault;
/// - opts out of transparent huge pages, so that khugepaged never collapses this
///   process's pages: a collapse copies 2 MiB inside the kernel without a preemption
///   point, and in the VM it held a CPU, the SCHED_FIFO nodes on it included, for up to
///   2 ms at a time (a scheduler trace of the 1 -> 2 upshift; the system-wide setting,
///   `transparent_hugepage=never`, keeps other processes' collapses away too).
#[cfg(any(feature = "socketcan", feature = "udp_multicast"))]
fn prepare_memory(name: &str) {
    use nix::sys::mman::{mlockall, MlockAllFlags};
    match mlockall(MlockAllFlags::MCL_CURRENT) {
        Ok(()) => tracing::info!("{name}: memory locked (no page reads from disk in a cycle)"),
        Err(e) => tracing::info!(
            "{name}: memory not locked ({e}): a page read from disk may delay a cycle; \
             as root, or with a higher RLIMIT_MEMLOCK (ulimit -l), it is"
        ),
    }
    if let Err(e) = nix::sys::prctl::set_thp_disable(true) {
        tracing::info!(
            "{name}: transparent huge pages not disabled ({e}): khugepaged may delay a cycle"
        );
    }
}

/// The whole life of a node binary on an interface: open it (or explain why not), run
/// until SIGINT/SIGTERM, log what happened. `iface` is a SocketCAN interface
/// (`vcan0`, `can0`) or a python-can `udp_multicast` bus
/// ([`crate::udp_multicast::Endpoint::from_iface`] has the syntax).
#[cfg(any(feature = "socketcan", feature = "udp_multicast"))]
pub fn serve<N: Node>(
    name: &str,
    iface: &str,
    node: N,
    clock: Clock,
    events: EventSink,
) -> std::process::ExitCode {
    serve_with(name, iface, node, clock, events, |_: &mut N| {
        Ok(None::<NoSide>)
    })
}

/// [`serve`], and on a SocketCAN interface in real time a [`Side`] path that
/// `open_side` opens (inside the runtime, which its sockets need) or declines
/// (`Ok(None)`); an `Err` is said and ends the process with status 2. Elsewhere (a
/// udp_multicast bus, lockstep time) `open_side` is not called: the node's frames
/// carry everything.
#[cfg(any(feature = "socketcan", feature = "udp_multicast"))]
pub fn serve_with<N: Node, S: Side<N>>(
    name: &str,
    iface: &str,
    mut node: N,
    clock: Clock,
    mut events: EventSink,
    open_side: impl FnOnce(&mut N) -> Result<Option<S>, String>,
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
        #[cfg(feature = "udp_multicast")]
        if let Some(endpoint) = crate::udp_multicast::Endpoint::from_iface(iface) {
            let opened = endpoint.and_then(|e| {
                crate::udp_multicast::UdpMulticastTransport::open(&e).map_err(|e| e.to_string())
            });
            return serve_on(
                name,
                &mut node,
                opened,
                None::<&mut NoSide>,
                &clock,
                &mut events,
                |t| {
                    let udp = t.stats();
                    format!(
                        "own_dropped={} malformed={} error_frames={} fd_frames={}",
                        udp.own, udp.malformed, udp.error_frames, udp.fd_frames
                    )
                },
            )
            .await;
        }
        #[cfg(feature = "socketcan")]
        {
            let opened =
                crate::socketcan::SocketCanTransport::open(iface).map_err(|e| e.to_string());
            let mut side = None;
            if opened.is_ok() && matches!(clock, Clock::Realtime) {
                match open_side(&mut node) {
                    Ok(s) => side = s,
                    Err(e) => {
                        eprintln!("{name}: {e}");
                        return std::process::ExitCode::from(2);
                    }
                }
            }
            serve_on(
                name,
                &mut node,
                opened,
                side.as_mut(),
                &clock,
                &mut events,
                |t| format!("error_frames={}", t.error_frames()),
            )
            .await
        }
        #[cfg(not(feature = "socketcan"))]
        {
            eprintln!("{name}: '{iface}': this build has no SocketCAN support");
            std::process::ExitCode::from(2)
        }
    })
}

/// Runs `node` on the transport `opened` (or says why it could not be opened, exit
/// status 2) with the chosen clock, and logs the run's counts at the end: the loop's,
/// then the transport's own (`counts`, as `key=value` pairs).
#[cfg(any(feature = "socketcan", feature = "udp_multicast"))]
async fn serve_on<N: Node, T: crate::Transport, S: Side<N>>(
    name: &str,
    node: &mut N,
    opened: Result<T, String>,
    side: Option<&mut S>,
    clock: &Clock,
    events: &mut EventSink,
    counts: impl Fn(&T) -> String,
) -> std::process::ExitCode {
    let mut transport = match opened {
        Ok(t) => t,
        Err(e) => {
            eprintln!("{name}: {e}");
            return std::process::ExitCode::from(2);
        }
    };
    let stats = run_on(name, node, &mut transport, side, clock, events).await;
    tracing::info!(
        received = stats.received,
        sent = stats.sent,
        send_errors = stats.send_errors,
        receive_errors = stats.receive_errors,
        max_lateness_us = stats.max_lateness.as_micros() as u64,
        max_cycle_work_us = stats.max_cycle_work.as_micros() as u64,
        max_cycle_work_at_s = stats.max_cycle_work_at.as_secs_f64(),
        "{name} stopped {}",
        counts(&transport)
    );
    std::process::ExitCode::SUCCESS
}

/// Runs `node` on an open transport with the chosen clock.
#[cfg(any(feature = "socketcan", feature = "udp_multicast"))]
async fn run_on<N: Node, T: crate::Transport, S: Side<N>>(
    name: &str,
    node: &mut N,
    transport: &mut T,
    side: Option<&mut S>,
    clock: &Clock,
    events: &mut EventSink,
) -> crate::run::RunStats {
    let on = transport.name().to_string();
    if matches!(clock, Clock::Realtime) {
        prepare_memory(name);
        tracing::info!("{name} running on {on}");
    }
    match (clock, side) {
        (Clock::Realtime, Some(side)) => {
            realtime_with(
                node,
                transport,
                side,
                Timer::Precise,
                shutdown_signal(),
                &mut |e, wall| events.emit(e, wall),
            )
            .await
        }
        (Clock::Realtime, None) => {
            realtime(
                node,
                transport,
                Timer::Precise,
                shutdown_signal(),
                &mut |e, wall| events.emit(e, wall),
            )
            .await
        }
        (Clock::Lockstep(p), _) => {
            match pin_to_one_cpu() {
                Ok(cpu) => tracing::info!("lockstep: pinned to CPU {cpu}, so that this node's frames keep their order on {on}"),
                Err(e) => tracing::warn!("lockstep: cannot pin to one CPU ({e}): on vcan this node's frames may reach the others out of order, which the step's frame count catches but a log's order within a step may show"),
            }
            tracing::info!("{name} running on {on} in lockstep time (waiting for SIM_Step)");
            lockstep(node, transport, p, shutdown_signal(), &mut |e, wall| {
                events.emit(e, wall)
            })
            .await
        }
    }
}
