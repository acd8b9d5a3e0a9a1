//! `dct-paper`: regenerate the paper's figures and tables.
//!
//!   dct-paper actuator --out DIR [--params FILE]   Figures 13-20, stability scan, table.md
//!   dct-paper shift --out DIR                      Figures 21 and 22
//!   dct-paper all --out DIR                        both, into DIR/actuator and DIR/shift

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use dct_actuator::ActuatorParams;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Reproduce the results of Liu et al. (2017), "Modeling and simulation study of a novel
/// electromechanical clutch actuation system", from this workspace's models.
///
/// Writes CSV of every figure (and PNG, when /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf
/// is installed; otherwise the report says why not) and prints our numbers next to the
/// paper's. An error (unreadable or invalid parameter file, unwritable folder) is one line
/// on standard error and exit status 1.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// The actuator results: Figures 13-20 (figNN_*.csv/.png), the closed-loop stability
    /// scan (stability.csv/.png) and the table of the paper's values against ours
    /// (table.md, also printed).
    Actuator {
        /// Output folder, created if missing.
        #[arg(long, value_name = "DIR", default_value = "out/paper/actuator")]
        out: PathBuf,
        /// Parameter file (TOML, same layout as actuator/config/actuator.toml); default:
        /// the compiled-in copy of that file.
        #[arg(long, value_name = "FILE")]
        params: Option<PathBuf>,
    },
    /// The 1 -> 2 upshift at 25 % throttle in closed loop (TCU core and the paper plant),
    /// with and without the assist spring: Figures 21 and 22 (fig21_upshift.csv/.png,
    /// fig22_motor_power.csv/.png); prints the phase durations, jerk and motor power.
    Shift {
        /// Output folder, created if missing.
        #[arg(long, value_name = "DIR", default_value = "out/paper/shift")]
        out: PathBuf,
    },
    /// Both, with the default parameters: DIR/actuator and DIR/shift.
    All {
        /// Output folder, created if missing.
        #[arg(long, value_name = "DIR", default_value = "out/paper")]
        out: PathBuf,
    },
}

fn main() -> ExitCode {
    let args = Args::parse();
    let done = match &args.cmd {
        Cmd::Actuator { out, params } => actuator(out, params.as_deref()),
        Cmd::Shift { out } => shift(out),
        Cmd::All { out } => {
            actuator(&out.join("actuator"), None).and_then(|()| shift(&out.join("shift")))
        }
    };
    match done {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // one line: the context chain, no backtrace, no "Caused by" block
            eprintln!("dct-paper: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn actuator(out: &Path, params: Option<&Path>) -> Result<()> {
    let p = match params {
        Some(f) => {
            let text =
                std::fs::read_to_string(f).with_context(|| format!("reading {}", f.display()))?;
            ActuatorParams::from_toml_str(&text).with_context(|| format!("in {}", f.display()))?
        }
        None => ActuatorParams::default(),
    };
    let t0 = std::time::Instant::now();
    let report = dct_paper::actuator::reproduce(out, &p)?;
    print!("{report}");
    println!(
        "wrote {} files to {} in {:.1} s",
        report.files.len(),
        out.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

fn shift(out: &Path) -> Result<()> {
    let sum = dct_paper::shift::write_figures(out)?;
    println!("{sum}");
    println!("figures in {}", out.display());
    Ok(())
}
