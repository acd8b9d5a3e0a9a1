//! `dct-sim sweep`: every combination of a sweep file's parameters
//! ([`crate::scenario::sweep::SweepFile`]) run as a closed loop in virtual time (the TCU
//! core with the `tcu` binary's calibration, the paper plant), one CSV row per run.
//!
//! A run is a pure function of its parameters, so runs go to any core in any order
//! (rayon) and the rows are sorted by run number: the same file gives the same CSV on any
//! machine, with any number of threads. A shard (`--shard i/n`) runs the runs whose number
//! is `i` modulo `n`; [`merge`] puts shards back together into exactly the unsharded CSV, so
//! any scheduler (a Slurm array, a Kubernetes indexed Job, a CI matrix) can fan a sweep out
//! without a distribution layer of ours.
//!
//! What a row measures, from the plant's models every 1 ms ([`crate::paper::Trace`]) of the
//! run's first 1 -> 2 shift: the TCU's phase durations (fill, torque, inertia, end) and the
//! shift time (fill + torque + inertia), the torque and inertia phases from the physics
//! ([`crate::paper::Trace::physical_phases`]), the peak jerk (10 Hz comfort filter) from the
//! fill to 0.5 s after the shift, both motors' electrical energy (the integral of |u i|)
//! and the larger motor's peak u i over the shift, the tie-up torque (the largest torque
//! both clutches carry at once over the shift) and the engine's top speed over the run.
//! Without a completed 1 -> 2 shift the shift's columns are empty and the window is the
//! whole run.
use crate::paper::{ClosedLoop, Trace};
use crate::scenario::sweep::{Check, Param, SweepFile, METRICS};
use dct_actuator::Variant;
use dct_core::Frame;
use dct_io::BusError;
use dct_tcu::strategy::Calibration;
use std::time::Duration;

/// The parameters of one run and what it measured.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    pub run: usize,
    pub values: Vec<(Param, f64)>,
    /// One value per [`METRICS`] entry (`completed` as 1 or 0); `None`: not measured.
    pub metrics: Vec<Option<f64>>,
    /// The `pass:` bounds this run broke, as `column value > max`.
    pub failures: Vec<String>,
}

impl Outcome {
    pub fn passed(&self) -> bool {
        self.failures.is_empty()
    }
}

/// The TCU calibration and the plant of a run's parameters.
fn closed_loop(values: &[(Param, f64)], max: Duration) -> ClosedLoop {
    let mut cal = Calibration::force_aided();
    let mut wear = 0.0;
    for &(p, v) in values {
        match p {
            Param::KissErrorRad => cal.kiss_angle_rad += v,
            Param::TorquePhaseS => cal.torque_time = Duration::from_secs_f64(v),
            Param::WearMm => wear = v,
            Param::Throttle | Param::Grade => {}
        }
    }
    let condition = dct_plant::force_aided::Condition {
        wear_mm: wear,
        ..Default::default()
    };
    let plant = dct_plant::force_aided::paper_plant_in(
        &dct_vehicle::Vehicle::builtin(),
        Variant::ForceAided,
        [condition; 2],
    );
    ClosedLoop {
        variant: Variant::ForceAided,
        plant,
        cal,
        every: Duration::from_millis(1),
        max,
    }
}

/// Runs run `index` of `file`, every frame to `sink`.
pub fn run_one(
    file: &SweepFile,
    index: usize,
    sink: impl FnMut(Duration, &Frame),
) -> Result<Outcome, BusError> {
    let values = file.values(index);
    let mut sc = file.scenario.clone();
    for &(p, v) in &values {
        sc = match p {
            Param::Throttle => sc.with_throttle(v),
            Param::Grade => sc.with_grade(v),
            _ => sc,
        };
    }
    let end = sc.end();
    let trace = closed_loop(&values, end).sampled(sc, |_, _| false, sink)?;
    let metrics = measure(&trace);
    let failures = judge(file, &metrics);
    Ok(Outcome {
        run: index,
        values,
        metrics,
        failures,
    })
}

/// The row's measurements, in [`METRICS`] order.
pub fn measure(trace: &Trace) -> Vec<Option<f64>> {
    let shift = trace.shift_times();
    let physical = shift.and_then(|t| trace.physical_phases(t.fill));
    let last = trace.samples.last().map_or(0.0, |s| s.t);
    let (from, to) = shift.map_or((0.0, last), |t| (t.fill, t.done));
    let w = &trace.samples[trace.window(from, to)];
    let dt = crate::paper::SAMPLE_S;
    let energy = w
        .iter()
        .map(|s| (s.electrical_w[0].abs() + s.electrical_w[1].abs()) * dt)
        .sum::<f64>();
    let peak_power = w
        .iter()
        .map(|s| s.electrical_w[0].max(s.electrical_w[1]))
        .fold(0.0f64, f64::max);
    let tie_up = w
        .iter()
        .map(|s| s.clutch_torque_nm[0].abs().min(s.clutch_torque_nm[1].abs()))
        .fold(0.0f64, f64::max);
    let max_rpm = trace
        .samples
        .iter()
        .map(|s| s.engine_rpm)
        .fold(0.0f64, f64::max);
    let jerk_to = shift.map_or(last, |t| t.done + 0.5);
    let out = |name: &str| -> Option<f64> {
        Some(match name {
            "completed" => f64::from(u8::from(shift.is_some())),
            "fill_s" => shift?.fill_s(),
            "torque_s" => shift?.torque_s(),
            "inertia_s" => shift?.inertia_s(),
            "end_s" => shift?.end_s(),
            "shift_s" => shift?.shift_s(),
            "torque_physical_s" => physical?.torque_s(),
            "inertia_physical_s" => physical?.inertia_s(),
            "peak_jerk_m_s3" => trace.peak_jerk(from, jerk_to),
            "motor_energy_j" => energy,
            "peak_power_w" => peak_power,
            "tie_up_nm" => tie_up,
            "max_engine_rpm" => max_rpm,
            _ => return None,
        })
    };
    METRICS.iter().map(|m| out(m)).collect()
}

/// The `pass:` bounds `metrics` breaks.
fn judge(file: &SweepFile, metrics: &[Option<f64>]) -> Vec<String> {
    let mut out = Vec::new();
    for (name, check) in &file.pass {
        let Some(i) = METRICS.iter().position(|m| m == name) else {
            continue;
        };
        let v = metrics[i];
        match (check, v) {
            (Check::Flag(want), Some(v)) if (v != 0.0) != *want => {
                out.push(format!("{name} {}", v != 0.0));
            }
            (Check::Range { .. }, None) => out.push(format!("{name} not measured")),
            (Check::Range { min, max }, Some(v)) => {
                if let Some(m) = min.filter(|m| v < *m) {
                    out.push(format!("{name} {} < {}", fmt(v), fmt(m)));
                }
                if let Some(m) = max.filter(|m| v > *m) {
                    out.push(format!("{name} {} > {}", fmt(v), fmt(m)));
                }
            }
            _ => {}
        }
    }
    out
}

/// Numbers in the CSV: six decimals, so a row is the same text on every machine.
fn fmt(v: f64) -> String {
    format!("{v:.6}")
}

/// The CSV's header for `file`.
pub fn header(file: &SweepFile) -> String {
    let mut cols = vec!["run".to_string()];
    cols.extend(file.vary.iter().map(|(p, _)| p.name().to_string()));
    cols.extend(METRICS.iter().map(|m| m.to_string()));
    cols.extend(["pass".to_string(), "failures".to_string()]);
    cols.join(",")
}

/// One CSV row (no line end).
pub fn row(o: &Outcome) -> String {
    let mut cols = vec![o.run.to_string()];
    cols.extend(o.values.iter().map(|(_, v)| fmt(*v)));
    cols.extend(o.metrics.iter().map(|m| m.map_or(String::new(), fmt)));
    cols.push(u8::from(o.passed()).to_string());
    // `;` between failures: no field holds a comma, so no quoting is needed.
    cols.push(o.failures.join("; "));
    cols.join(",")
}

/// A shard of a sweep: runs `index`, `index + count`, ... (0-based `index`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// The run numbers of this shard out of `runs`.
    pub fn runs(self, runs: usize) -> impl Iterator<Item = usize> {
        (self.index..runs).step_by(self.count.max(1))
    }
}

impl std::str::FromStr for Shard {
    type Err = String;
    /// `I/N` with 0 <= I < N (0-based, as a Slurm array's SLURM_ARRAY_TASK_ID from 0 or
    /// a Kubernetes indexed Job's JOB_COMPLETION_INDEX).
    fn from_str(s: &str) -> Result<Self, String> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| format!("{s:?}: expected I/N, e.g. 0/4"))?;
        let index: usize = i
            .trim()
            .parse()
            .map_err(|_| format!("{i:?} is not a shard number"))?;
        let count: usize = n
            .trim()
            .parse()
            .map_err(|_| format!("{n:?} is not a shard count"))?;
        if count == 0 || index >= count {
            return Err(format!("shard {index}/{count}: expected 0 <= I < N"));
        }
        Ok(Shard { index, count })
    }
}

/// Merges shard CSVs (each with the same header) into the unsharded CSV: rows sorted by
/// run number. A header that differs, a run given twice or a run missing between 0 and the
/// largest is an error naming it (a lost shard must not pass for a smaller sweep).
pub fn merge(inputs: &[(String, String)]) -> Result<String, String> {
    let mut header: Option<(&str, &str)> = None;
    let mut rows: Vec<(usize, &str, &str)> = Vec::new();
    for (name, text) in inputs {
        let mut lines = text.lines();
        let h = lines.next().ok_or_else(|| format!("{name}: empty"))?;
        match header {
            None => header = Some((name, h)),
            Some((first, h0)) if h0 != h => {
                return Err(format!("{name}: its header differs from {first}'s"));
            }
            Some(_) => {}
        }
        for (i, line) in lines.enumerate().filter(|(_, l)| !l.is_empty()) {
            let run = line
                .split(',')
                .next()
                .and_then(|r| r.parse::<usize>().ok())
                .ok_or_else(|| format!("{name}:{}: no run number", i + 2))?;
            rows.push((run, line, name));
        }
    }
    let (_, header) = header.ok_or("no input")?;
    rows.sort_by_key(|r| r.0);
    for (k, w) in rows.windows(2).enumerate() {
        if w[0].0 == w[1].0 {
            return Err(format!("run {} is in {} and in {}", w[0].0, w[0].2, w[1].2));
        }
        if w[1].0 != w[0].0 + 1 {
            return Err(format!(
                "runs {} to {} are missing (after row {k})",
                w[0].0 + 1,
                w[1].0 - 1
            ));
        }
    }
    if rows.first().is_some_and(|r| r.0 != 0) {
        return Err(format!("runs 0 to {} are missing", rows[0].0 - 1));
    }
    let mut out =
        String::with_capacity(header.len() + rows.iter().map(|r| r.1.len() + 1).sum::<usize>());
    out.push_str(header);
    out.push('\n');
    for (_, line, _) in rows {
        out.push_str(line);
        out.push('\n');
    }
    Ok(out)
}

/// The columns the summary figure draws, against the sweep's first parameter.
const FIGURE: [(&str, &str); 4] = [
    ("shift_s", "shift time (TCU) [s]"),
    ("inertia_physical_s", "inertia phase (physics) [s]"),
    ("peak_jerk_m_s3", "peak jerk [m/s^3]"),
    ("motor_energy_j", "motor energy [J]"),
];

/// Draws a sweep CSV's summary: shift time, inertia phase, peak jerk and motor energy
/// against the first parameter (the column after `run`), one dot per run.
pub fn summary_png(csv: &str, title: &str, path: &std::path::Path) -> anyhow::Result<()> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let x_name = header.get(1).copied().unwrap_or("run");
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let num = |r: &[&str], col: usize| r.get(col).and_then(|v| v.parse::<f64>().ok());
    let panels = FIGURE
        .iter()
        .filter_map(|(name, label)| {
            let col = header.iter().position(|h| h == name)?;
            Some(dct_plot::Scatter {
                y_label: label.to_string(),
                points: rows
                    .iter()
                    .filter_map(|r| Some((num(r, 1)?, num(r, col)?)))
                    .collect(),
            })
        })
        .collect::<Vec<_>>();
    dct_plot::scatter_png(path, title, x_name, &panels)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn csv(rows: &[&str]) -> String {
        let mut s = "run,x\n".to_string();
        for r in rows {
            s.push_str(r);
            s.push('\n');
        }
        s
    }

    #[test]
    fn merged_shards_are_the_unsharded_rows_in_order() {
        let whole = csv(&["0,a", "1,b", "2,c", "3,d", "4,e"]);
        let shards = [0, 1].map(|i| {
            let rows: Vec<&str> = whole.lines().skip(1).skip(i).step_by(2).collect();
            (format!("s{i}"), csv(&rows))
        });
        assert_eq!(merge(&shards).as_deref(), Ok(whole.as_str()));
    }

    #[test]
    fn a_lost_or_doubled_shard_is_an_error() {
        let a = ("a".to_string(), csv(&["0,a", "2,c"]));
        let b = ("b".to_string(), csv(&["1,b", "2,c"]));
        assert_eq!(merge(&[a.clone(), b]), Err("run 2 is in a and in b".into()));
        let c = ("c".to_string(), csv(&["3,d"]));
        assert_eq!(
            merge(&[a.clone(), c]),
            Err("runs 1 to 1 are missing (after row 0)".into())
        );
        let d = ("d".to_string(), "run,y\n1,b\n".to_string());
        assert_eq!(merge(&[a, d]), Err("d: its header differs from a's".into()));
    }

    #[test]
    fn shards_split_the_runs_without_overlap() {
        let s: Shard = "1/4".parse().expect("valid");
        assert_eq!(s.runs(10).collect::<Vec<_>>(), vec![1, 5, 9]);
        assert!("4/4".parse::<Shard>().is_err());
        assert!("x".parse::<Shard>().is_err());
        assert!("0/0".parse::<Shard>().is_err());
    }
}
