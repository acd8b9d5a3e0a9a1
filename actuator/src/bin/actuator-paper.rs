//! Regenerate the paper's actuator figures (13-20), the stability scan and the comparison
//! table: `cargo run --release -p dct-actuator --bin actuator-paper -- --out DIR`.

use anyhow::Result;
use clap::Parser;
use dct_actuator::{paper, ActuatorParams};
use std::path::PathBuf;

/// Reproduce the actuator results of Liu et al. (2017), "Modeling and simulation study of a
/// novel electromechanical clutch actuation system": CSV (and PNG) of Figures 13-20, the
/// closed-loop stability scan, and a table of the paper's values against ours.
#[derive(Parser, Debug)]
#[command(version, about, long_about = None)]
struct Args {
    /// Output folder (created if missing) for figNN_*.csv/png, stability.csv/png, table.md.
    #[arg(long, default_value = "out/actuator-paper")]
    out: PathBuf,
    /// Parameter file (TOML, same layout as actuator/config/actuator.toml); default: the
    /// compiled-in copy of that file.
    #[arg(long)]
    params: Option<PathBuf>,
}

fn main() -> Result<()> {
    let args = Args::parse();
    let p = match &args.params {
        Some(f) => ActuatorParams::from_toml_file(f)?,
        None => ActuatorParams::default(),
    };
    let t0 = std::time::Instant::now();
    let report = paper::reproduce(&args.out, &p)?;
    print!("{report}");
    println!(
        "wrote {} files to {} in {:.1} s",
        report.files.len(),
        args.out.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
