//! Sweep files (`dct-sim sweep FILE`): one scenario, the parameters to vary over it, and the
//! bounds a run must keep. Read with the scenario's YAML rules (the same number forms, an
//! error names the file, the line and the field). The schema, in tools/scenarios/README.md:
//!
//! ```yaml
//! name: upshift_sweep
//! scenario: paper_upshift.yaml       # relative to this file
//! vary:                              # every combination runs (a grid)
//!   throttle: [20, 25, 30]           # a list, or
//!   kiss_error_rad: {from: -0.3, to: 0.3, steps: 7}   # evenly spaced, ends included
//! pass:                              # bounds on the result's columns
//!   completed: true
//!   peak_jerk_m_s3: {max: 10}
//! ```
use super::{field, range, Ctx, Scalar, Scenario, ScenarioError};
use saphyr::{MarkedYaml, YamlData};
use std::path::Path;

/// What a sweep can vary.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Param {
    /// Every non-zero throttle value of the scenario [%] ([`Scenario::with_throttle`]).
    Throttle,
    /// The road grade for the whole run [%] ([`Scenario::with_grade`]).
    Grade,
    /// The TCU's kiss point minus the plant's, both clutches [rad of motor angle]: a
    /// calibration error the TCU does not know about.
    KissErrorRad,
    /// The TCU's torque phase [s] (`Calibration::torque_time`).
    TorquePhaseS,
    /// Lining wear of both clutches [mm] (the plant's; the plates touch later).
    WearMm,
}

impl Param {
    pub const ALL: [Param; 5] = [
        Param::Throttle,
        Param::Grade,
        Param::KissErrorRad,
        Param::TorquePhaseS,
        Param::WearMm,
    ];

    /// The name in sweep files and in the CSV's header.
    pub fn name(self) -> &'static str {
        match self {
            Param::Throttle => "throttle",
            Param::Grade => "grade",
            Param::KissErrorRad => "kiss_error_rad",
            Param::TorquePhaseS => "torque_phase_s",
            Param::WearMm => "wear_mm",
        }
    }

    /// The values a file may give.
    fn limits(self) -> (f64, f64) {
        match self {
            Param::Throttle => range("DRV_ThrottlePedal"),
            Param::Grade => range("DRV_RoadGrade"),
            // Beyond +-5 rad (a sixth of the clearance's travel) the fill aims at
            // another clutch's kiss point than this one's: not a calibration error.
            Param::KissErrorRad => (-5.0, 5.0),
            // One 10 ms TCU cycle at least; the TCU's shift must fit its 1.5 s bound.
            Param::TorquePhaseS => (0.01, 1.5),
            Param::WearMm => (0.0, dct_plant::force_aided::MAX_WEAR_MM),
        }
    }
}

/// The result columns a `pass:` bound may name: `completed` takes true or false, the
/// others `{min: .., max: ..}` (either or both). A run with a bounded column empty (no
/// shift to measure) fails that bound.
pub const METRICS: [&str; 13] = [
    "completed",
    "fill_s",
    "torque_s",
    "inertia_s",
    "end_s",
    "shift_s",
    "torque_physical_s",
    "inertia_physical_s",
    "peak_jerk_m_s3",
    "motor_energy_j",
    "peak_power_w",
    "tie_up_nm",
    "max_engine_rpm",
];

/// A bound of `pass:`.
#[derive(Debug, Clone, PartialEq)]
pub enum Check {
    Flag(bool),
    Range { min: Option<f64>, max: Option<f64> },
}

/// A validated sweep file.
#[derive(Debug, Clone)]
pub struct SweepFile {
    pub name: String,
    /// The file, as named in errors.
    pub label: String,
    pub scenario: Scenario,
    /// The parameters in the file's order, each with its values.
    pub vary: Vec<(Param, Vec<f64>)>,
    pub pass: Vec<(&'static str, Check)>,
}

/// At most this many runs: a typo in a range should not queue a year of runs.
pub const MAX_RUNS: usize = 1_000_000;

impl SweepFile {
    /// Reads and validates a sweep file and the scenario it names.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        let label = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| ScenarioError(format!("{label}: cannot read: {e}")))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Self::parse(&text, &label, dir)
    }

    /// Validates sweep text; `label` names it in errors, `dir` is where `scenario:` is
    /// looked up.
    pub fn parse(text: &str, label: &str, dir: &Path) -> Result<Self, ScenarioError> {
        let ctx = Ctx { label };
        let docs = super::documents(text, label)?;
        let [root] = docs.as_slice() else {
            return Err(ctx.err(None, "", "expected one YAML document"));
        };
        let top = ctx.mapping(
            root,
            "",
            &["name", "scenario", "vary"],
            &["name", "description", "scenario", "vary", "pass"],
        )?;
        let get = |k: &str| field(&top, k);
        let need = |k: &str| {
            get(k).ok_or_else(|| ctx.err(Some(root), "", &format!("missing field '{k}'")))
        };
        let name = ctx.text(need("name")?, "name")?;
        let sc_node = need("scenario")?;
        let file = ctx.text(sc_node, "scenario")?;
        let scenario = Scenario::load(dir.join(&file))
            .map_err(|e| ctx.err(Some(sc_node), "scenario", &e.0))?;
        let vary = vary(&ctx, need("vary")?)?;
        let runs = vary
            .iter()
            .try_fold(1usize, |n, (_, v)| n.checked_mul(v.len()))
            .filter(|n| *n <= MAX_RUNS);
        if runs.is_none() {
            let what = format!("more than {MAX_RUNS} combinations");
            return Err(ctx.err(Some(need("vary")?), "vary", &what));
        }
        let pass = match get("pass") {
            Some(node) => pass(&ctx, node)?,
            None => Vec::new(),
        };
        Ok(SweepFile {
            name,
            label: label.to_string(),
            scenario,
            vary,
            pass,
        })
    }

    /// Number of runs: every combination of the values.
    pub fn runs(&self) -> usize {
        self.vary.iter().map(|(_, v)| v.len()).product()
    }

    /// The parameters of run `index` (0-based; the last parameter changes fastest).
    pub fn values(&self, index: usize) -> Vec<(Param, f64)> {
        let mut rest = index;
        let mut out: Vec<(Param, f64)> = self
            .vary
            .iter()
            .rev()
            .map(|(p, vals)| {
                let v = vals[rest % vals.len()];
                rest /= vals.len();
                (*p, v)
            })
            .collect();
        out.reverse();
        out
    }
}

fn vary(ctx: &Ctx<'_>, node: &MarkedYaml<'_>) -> Result<Vec<(Param, Vec<f64>)>, ScenarioError> {
    let names = Param::ALL.map(Param::name);
    let fields = ctx.mapping(node, "vary", &[], &names)?;
    if fields.is_empty() {
        return Err(ctx.err(Some(node), "vary", "nothing to vary"));
    }
    let mut out = Vec::new();
    for (key, _, v) in fields {
        let p = Param::ALL
            .into_iter()
            .find(|p| p.name() == key)
            .ok_or_else(|| ctx.err(Some(v), "vary", "unknown parameter"))?;
        let path = format!("vary.{key}");
        let (lo, hi) = p.limits();
        let values = match &v.data {
            YamlData::Sequence(items) if !items.is_empty() => items
                .iter()
                .enumerate()
                .map(|(i, x)| ctx.number(x, &format!("{path}[{i}]"), Some(lo), Some(hi), false))
                .collect::<Result<Vec<_>, _>>()?,
            YamlData::Mapping(_) => spaced(ctx, v, &path, lo, hi)?,
            _ => {
                let what = "expected a list of values or {from: .., to: .., steps: ..}";
                return Err(ctx.err(Some(v), &path, what));
            }
        };
        out.push((p, values));
    }
    Ok(out)
}

/// `{from: A, to: B, steps: N}`: N values from A to B, both included.
fn spaced(
    ctx: &Ctx<'_>,
    node: &MarkedYaml<'_>,
    path: &str,
    lo: f64,
    hi: f64,
) -> Result<Vec<f64>, ScenarioError> {
    let f = ctx.mapping(
        node,
        path,
        &["from", "to", "steps"],
        &["from", "to", "steps"],
    )?;
    let field = |k: &str| field(&f, k).unwrap_or(node);
    let from = ctx.number(
        field("from"),
        &format!("{path}.from"),
        Some(lo),
        Some(hi),
        false,
    )?;
    let to = ctx.number(
        field("to"),
        &format!("{path}.to"),
        Some(lo),
        Some(hi),
        false,
    )?;
    let steps_node = field("steps");
    let steps = ctx.number(steps_node, &format!("{path}.steps"), Some(1.0), None, false)?;
    if steps.fract() != 0.0 || steps > MAX_RUNS as f64 {
        let what = format!("expected a whole number of values 1..{MAX_RUNS}");
        return Err(ctx.err(Some(steps_node), &format!("{path}.steps"), &what));
    }
    let n = steps as usize;
    if n == 1 {
        return Ok(vec![from]);
    }
    Ok((0..n)
        .map(|i| from + (to - from) * i as f64 / (n - 1) as f64)
        .collect())
}

fn pass(ctx: &Ctx<'_>, node: &MarkedYaml<'_>) -> Result<Vec<(&'static str, Check)>, ScenarioError> {
    let fields = ctx.mapping(node, "pass", &[], &METRICS)?;
    let mut out = Vec::new();
    for (key, _, v) in fields {
        let path = format!("pass.{key}");
        let name = METRICS
            .iter()
            .copied()
            .find(|m| *m == key)
            .unwrap_or("completed");
        let check = if name == "completed" {
            match super::scalar(v) {
                Scalar::Bool(b) => Check::Flag(b),
                _ => return Err(ctx.err(Some(v), &path, "expected true or false")),
            }
        } else {
            let b = ctx.mapping(v, &path, &[], &["min", "max"])?;
            let get = |k: &str| field(&b, k);
            let num = |k: &str| {
                get(k)
                    .map(|n| ctx.number(n, &format!("{path}.{k}"), None, None, false))
                    .transpose()
            };
            let (min, max) = (num("min")?, num("max")?);
            if min.is_none() && max.is_none() {
                return Err(ctx.err(Some(v), &path, "expected min, max or both"));
            }
            if let (Some(a), Some(b)) = (min, max) {
                if a > b {
                    return Err(ctx.err(Some(v), &path, "min is above max"));
                }
            }
            Check::Range { min, max }
        };
        out.push((name, check));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir() -> &'static Path {
        Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../tools/scenarios"))
    }

    fn parse(text: &str) -> Result<SweepFile, ScenarioError> {
        SweepFile::parse(text, "s.yaml", dir())
    }

    #[test]
    fn a_grid_runs_every_combination_with_the_last_parameter_fastest() {
        let s = parse(
            "name: s\nscenario: paper_upshift.yaml\nvary:\n  throttle: [20, 30]\n  \
             kiss_error_rad: {from: -0.2, to: 0.2, steps: 3}\npass:\n  completed: true\n  \
             peak_jerk_m_s3: {max: 10}\n",
        )
        .expect("valid");
        assert_eq!(s.runs(), 6);
        assert_eq!(
            s.values(0),
            vec![(Param::Throttle, 20.0), (Param::KissErrorRad, -0.2)]
        );
        assert_eq!(s.values(4)[1], (Param::KissErrorRad, 0.0));
        assert_eq!(
            s.values(5),
            vec![(Param::Throttle, 30.0), (Param::KissErrorRad, 0.2)]
        );
        assert_eq!(
            s.pass[1],
            (
                "peak_jerk_m_s3",
                Check::Range {
                    min: None,
                    max: Some(10.0)
                }
            )
        );
    }

    #[test]
    fn bad_files_name_the_line_and_the_field() {
        let cases = [
            ("name: s\nscenario: paper_upshift.yaml\nvary:\n  throttle: [20, 130]\n", "s.yaml:4: vary.throttle[1]: expected a number 0..100, got 130"),
            ("name: s\nscenario: paper_upshift.yaml\nvary:\n  speed: [1]\n", "s.yaml:4: vary.speed: unknown field"),
            ("name: s\nscenario: nowhere.yaml\nvary:\n  throttle: [1]\n", "s.yaml:2: scenario: "),
            ("name: s\nscenario: paper_upshift.yaml\nvary:\n  wear_mm: {from: 0, to: 0.1, steps: 2.5}\n", "vary.wear_mm.steps: expected a whole number"),
            ("name: s\nscenario: paper_upshift.yaml\nvary:\n  throttle: [1]\npass:\n  jerk: {max: 1}\n", "s.yaml:6: pass.jerk: unknown field"),
            ("name: s\nscenario: paper_upshift.yaml\nvary:\n  throttle: [1]\npass:\n  shift_s: {}\n", "pass.shift_s: expected min, max or both"),
            ("name: s\nscenario: paper_upshift.yaml\nvary:\n  throttle: {from: 0, to: 100, steps: 1001}\n  grade: {from: 0, to: 10, steps: 1001}\n", "vary: more than 1000000 combinations"),
        ];
        for (text, want) in cases {
            let e = parse(text).expect_err(text).0;
            assert!(e.contains(want), "{e:?} does not say {want:?}");
        }
    }
}
