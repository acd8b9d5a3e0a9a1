//! The `sweep` and `merge` subcommands: threads, the progress bar, files. The runs and the
//! CSV are `dct_sim::sweep`'s.
use anyhow::Context;
use dct_io::candump::LogWriter;
use dct_sim::scenario::sweep::SweepFile;
use dct_sim::sweep::{self, Outcome, Shard};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

pub struct Options {
    pub out: PathBuf,
    pub jobs: usize,
    pub shard: Shard,
    pub quiet: bool,
}

/// `dct-sim sweep`; the exit status.
pub fn main(file: &Path, opts: &Options, replay: Option<(usize, PathBuf)>) -> i32 {
    let sweep = match SweepFile::load(file) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("dct-sim sweep: {e}");
            return 2;
        }
    };
    let result = match replay {
        Some((k, log)) => replay_one(&sweep, k, &log),
        None => run_all(&sweep, opts),
    };
    result.unwrap_or_else(|e| {
        eprintln!("dct-sim sweep: {e:#}");
        2
    })
}

fn run_all(sweep: &SweepFile, opts: &Options) -> anyhow::Result<i32> {
    let runs: Vec<usize> = opts.shard.runs(sweep.runs()).collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs)
        .build()
        .context("starting the worker threads")?;
    let bar = ProgressBar::with_draw_target(Some(runs.len() as u64), target(opts.quiet));
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:40} {pos}/{len} runs, {rate}, ETA {eta} ({elapsed} so far)",
        )
        .context("progress bar template")?
        // indicatif's {per_sec} prints four decimals ("50.9675/s").
        .with_key(
            "rate",
            |state: &indicatif::ProgressState, w: &mut dyn std::fmt::Write| {
                let _ = write!(w, "{:.1} runs/s", state.per_sec());
            },
        ),
    );
    let started = Instant::now();
    let outcomes: Vec<Result<Outcome, String>> = pool.install(|| {
        runs.par_iter()
            .map(|&k| {
                let r = sweep::run_one(sweep, k, |_, _| {}).map_err(|e| format!("run {k}: {e}"));
                bar.inc(1);
                r
            })
            .collect()
    });
    bar.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    // collect() keeps the order of `runs` (ascending), whatever thread ran each.
    let outcomes = outcomes
        .into_iter()
        .collect::<Result<Vec<_>, _>>()
        .map_err(anyhow::Error::msg)?;
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("cannot create {}", opts.out.display()))?;
    let stem = if opts.shard == Shard::ALL {
        sweep.name.clone()
    } else {
        format!(
            "{}.shard-{}-of-{}",
            sweep.name, opts.shard.index, opts.shard.count
        )
    };
    let mut csv = sweep::header(sweep);
    csv.push('\n');
    for o in &outcomes {
        csv.push_str(&sweep::row(o));
        csv.push('\n');
    }
    let csv_path = opts.out.join(format!("{stem}.csv"));
    std::fs::write(&csv_path, &csv).with_context(|| format!("writing {}", csv_path.display()))?;
    let png_path = opts.out.join(format!("{stem}.png"));
    let png = sweep::summary_png(
        &csv,
        &format!("{} ({} runs)", sweep.name, outcomes.len()),
        &png_path,
    );
    let threads = pool.current_num_threads();
    let simulated: f64 = outcomes.len() as f64 * sweep.scenario.end().as_secs_f64();
    println!(
        "dct-sim sweep: {}: {} runs on {threads} thread{} in {wall:.2} s ({:.1} runs/s, {:.0}x real time); {} failed; {}",
        sweep.name,
        outcomes.len(),
        if threads == 1 { "" } else { "s" },
        outcomes.len() as f64 / wall.max(1e-9),
        simulated / wall.max(1e-9),
        outcomes.iter().filter(|o| !o.passed()).count(),
        csv_path.display()
    );
    match png {
        Ok(()) => println!("dct-sim sweep: summary figure {}", png_path.display()),
        Err(e) => eprintln!("dct-sim sweep: no figure: {e:#}"),
    }
    let failed: Vec<&Outcome> = outcomes.iter().filter(|o| !o.passed()).collect();
    for o in &failed {
        let params: Vec<String> = o
            .values
            .iter()
            .map(|(p, v)| format!("{}={v}", p.name()))
            .collect();
        println!(
            "FAILED run {} ({}): {}; replay: dct-sim sweep {} --run {} --log run-{}.log",
            o.run,
            params.join(" "),
            o.failures.join("; "),
            sweep.label,
            o.run,
            o.run
        );
    }
    Ok(if failed.is_empty() { 0 } else { 1 })
}

fn target(quiet: bool) -> ProgressDrawTarget {
    if quiet {
        ProgressDrawTarget::hidden()
    } else {
        // indicatif draws nothing when standard error is not a terminal.
        ProgressDrawTarget::stderr()
    }
}

/// `--run K --log LOG`: run K alone, its every frame to the log, its row printed.
fn replay_one(sweep: &SweepFile, k: usize, log: &Path) -> anyhow::Result<i32> {
    if k >= sweep.runs() {
        anyhow::bail!("run {k}: the sweep has runs 0 to {}", sweep.runs() - 1);
    }
    let f =
        std::fs::File::create(log).with_context(|| format!("cannot create {}", log.display()))?;
    let mut w = LogWriter::new(BufWriter::new(f), "vcan0");
    let mut err = None;
    let o = sweep::run_one(sweep, k, |t, frame| {
        if err.is_none() {
            err = w.write(t, frame).err();
        }
    })?;
    if let Some(e) = err {
        return Err(e).context("writing the log");
    }
    w.flush().context("writing the log")?;
    println!("{}", sweep::header(sweep));
    println!("{}", sweep::row(&o));
    eprintln!(
        "dct-sim sweep: run {k}: {} frames -> {}",
        w.frames(),
        log.display()
    );
    Ok(if o.passed() { 0 } else { 1 })
}

/// `dct-sim merge`; the exit status.
pub fn merge(out: &Path, shards: &[PathBuf]) -> i32 {
    let mut inputs = Vec::new();
    for p in shards {
        match std::fs::read_to_string(p) {
            Ok(t) => inputs.push((p.display().to_string(), t)),
            Err(e) => {
                eprintln!("dct-sim merge: cannot read {}: {e}", p.display());
                return 2;
            }
        }
    }
    let csv = match sweep::merge(&inputs) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("dct-sim merge: {e}");
            return 2;
        }
    };
    let written = std::fs::File::create(out).and_then(|mut f| f.write_all(csv.as_bytes()));
    if let Err(e) = written {
        eprintln!("dct-sim merge: cannot write {}: {e}", out.display());
        return 2;
    }
    let rows = csv.lines().count().saturating_sub(1);
    println!(
        "dct-sim merge: {rows} runs from {} shards -> {}",
        shards.len(),
        out.display()
    );
    let png = out.with_extension("png");
    let title = out
        .file_stem()
        .map_or("sweep".into(), |s| s.to_string_lossy().into_owned());
    match sweep::summary_png(&csv, &format!("{title} ({rows} runs)"), &png) {
        Ok(()) => println!("dct-sim merge: summary figure {}", png.display()),
        Err(e) => eprintln!("dct-sim merge: no figure: {e:#}"),
    }
    0
}
