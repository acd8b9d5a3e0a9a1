//! `stall-probe`: evidence, independent of the product, that the machine under a test
//! stalled (issue 14).
//!
//! The emulated VM the vcan0 tests run in can stop every process for tens of
//! milliseconds. A test may run again only when something that is no part of the
//! product saw such a stall: a lost-message DTC or a late frame is the product's own
//! symptom, and a flaky detector would be retried away. This probe is that witness. It
//! runs one thread on each CPU it may use, pinned, SCHED_FIFO above the nodes (the
//! scripts start it with `chrt -f 90`), each sleeping to the next multiple of
//! `--period-ms` and recording how late it woke. A node at a lower priority cannot delay
//! it, but the kernel's RT throttling can, when the real-time tasks of a CPU (the nodes
//! among them) used up their share: so the start line records the policy and the
//! throttling, and the tests count a stall only when every CPU's thread saw it at once
//! (a process stalls one CPU; the emulator stalls all of them).
//!
//! Output, one record per line, times in seconds since the probe started:
//!   `start cpus=0,1 period_ms=2 late_ms=5 policy=fifo rt_runtime_us=950000
//!   epoch=1766380000.123456` (t = 0 on the wall clock, gettimeofday seconds: candump's
//!   timestamps, to place a stall in a log)
//!   `late cpu=1 t=12.345678 late_ms=23.456` (a wake-up at least `--late-ms` late)
//!   `alive cpu=1 t=13.000 wakeups=500 max_late_ms=23.456` (each second, per CPU)
//! The file is written as it goes, so a probe ended by SIGTERM leaves every record.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::mpsc;
use std::thread;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use nix::sched::{sched_getaffinity, sched_setaffinity, CpuSet};
use nix::unistd::Pid;

const USAGE: &str = "\
Usage: stall-probe --out FILE [--period-ms MS] [--late-ms MS]

Records how late a top-priority thread per CPU wakes up (see the source's doc).
  --out FILE       where the records go (created or truncated)
  --period-ms MS   wake-up period (default 2)
  --late-ms MS     record every wake-up at least this late (default 5)
Run it SCHED_FIFO above the processes it watches (chrt -f 90); stop it with SIGTERM.";

struct Options {
    out: PathBuf,
    period: Duration,
    late: Duration,
}

fn parse(args: &[String]) -> Result<Options, String> {
    let mut out = None;
    let mut period_ms = 2.0;
    let mut late_ms = 5.0;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut value = |name: &str| it.next().ok_or_else(|| format!("{name} needs a value"));
        match a.as_str() {
            "--out" => out = Some(PathBuf::from(value("--out")?)),
            "--period-ms" => period_ms = number(value("--period-ms")?, "--period-ms")?,
            "--late-ms" => late_ms = number(value("--late-ms")?, "--late-ms")?,
            "-h" | "--help" => return Err(String::new()),
            other => return Err(format!("unknown argument {other:?}")),
        }
    }
    let out = out.ok_or("--out FILE is required")?;
    Ok(Options {
        out,
        period: Duration::from_secs_f64(period_ms / 1e3),
        late: Duration::from_secs_f64(late_ms / 1e3),
    })
}

fn number(s: &str, name: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v > 0.0 && v < 1e4 => Ok(v),
        _ => Err(format!("{name}: expected milliseconds > 0, got {s:?}")),
    }
}

/// One CPU's loop: sleep to the next deadline, measure the lateness, report.
fn watch(cpu: usize, start: Instant, o: &Options, tx: &mpsc::Sender<String>) {
    let mut set = CpuSet::new();
    // Unpinned, the thread would follow a stalled CPU's work elsewhere and see nothing.
    if set
        .set(cpu)
        .and_then(|()| sched_setaffinity(Pid::from_raw(0), &set))
        .is_err()
    {
        let _ = tx.send(format!("error cpu={cpu} pinning failed"));
        return;
    }
    let mut next = Instant::now() + o.period;
    let mut wakeups: u64 = 0;
    let mut max_late = Duration::ZERO;
    let mut report_at = Duration::from_secs(1);
    loop {
        if let Some(d) = next.checked_duration_since(Instant::now()) {
            thread::sleep(d);
        }
        let now = Instant::now();
        let late = now.saturating_duration_since(next);
        wakeups += 1;
        max_late = max_late.max(late);
        let t = now.duration_since(start);
        if late >= o.late {
            let line = format!(
                "late cpu={cpu} t={:.6} late_ms={:.3}",
                t.as_secs_f64(),
                ms(late)
            );
            if tx.send(line).is_err() {
                return;
            }
        }
        if t >= report_at {
            let line = format!(
                "alive cpu={cpu} t={:.3} wakeups={wakeups} max_late_ms={:.3}",
                t.as_secs_f64(),
                ms(max_late)
            );
            if tx.send(line).is_err() {
                return;
            }
            report_at += Duration::from_secs(1);
        }
        // After a stall, start the schedule again from now: no burst of catch-up wake-ups.
        next = if late > o.period {
            now + o.period
        } else {
            next + o.period
        };
    }
}

/// This process's scheduling policy: "fifo" when started under `chrt -f`.
fn policy() -> &'static str {
    // SAFETY: sched_getscheduler only reads the calling process's policy.
    match unsafe { libc::sched_getscheduler(0) } {
        libc::SCHED_FIFO => "fifo",
        libc::SCHED_RR => "rr",
        libc::SCHED_OTHER => "other",
        _ => "unknown",
    }
}

/// The kernel's RT throttling: microseconds per period the real-time tasks may run (-1:
/// off), or "unknown".
fn rt_runtime_us() -> String {
    std::fs::read_to_string("/proc/sys/kernel/sched_rt_runtime_us")
        .map_or_else(|_| "unknown".into(), |s| s.trim().to_string())
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let o = match parse(&args) {
        Ok(o) => o,
        Err(e) if e.is_empty() => {
            println!("{USAGE}");
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            eprintln!("stall-probe: {e}\n{USAGE}");
            return ExitCode::from(2);
        }
    };
    let mut file = match File::create(&o.out) {
        Ok(f) => BufWriter::new(f),
        Err(e) => {
            eprintln!("stall-probe: cannot create {}: {e}", o.out.display());
            return ExitCode::from(2);
        }
    };
    // The CPUs this process may run on (an affinity mask or a cpuset may leave gaps).
    let cpus: Vec<usize> = match sched_getaffinity(Pid::from_raw(0)) {
        Ok(set) => (0..CpuSet::count())
            .filter(|c| set.is_set(*c).unwrap_or(false))
            .collect(),
        Err(e) => {
            eprintln!("stall-probe: cannot read the CPU affinity: {e}");
            return ExitCode::from(1);
        }
    };
    let list: Vec<String> = cpus.iter().map(usize::to_string).collect();
    let start = Instant::now();
    let epoch = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default();
    let (tx, rx) = mpsc::channel();
    let _ = tx.send(format!(
        "start cpus={} period_ms={} late_ms={} policy={} rt_runtime_us={} epoch={:.6}",
        list.join(","),
        ms(o.period),
        ms(o.late),
        policy(),
        rt_runtime_us(),
        epoch.as_secs_f64()
    ));
    let o = std::sync::Arc::new(o);
    for cpu in cpus {
        let (tx, o) = (tx.clone(), o.clone());
        thread::spawn(move || watch(cpu, start, &o, &tx));
    }
    drop(tx);
    // The watchers never write: a write that blocks (a shared folder) must not delay them.
    for line in rx {
        if writeln!(file, "{line}")
            .and_then(|()| file.flush())
            .is_err()
        {
            eprintln!("stall-probe: cannot write {}", o.out.display());
            return ExitCode::from(1);
        }
    }
    ExitCode::SUCCESS
}
