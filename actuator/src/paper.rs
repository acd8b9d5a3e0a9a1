//! Reproduction of the paper's actuator results (Figures 13-20) and the comparison table.
//!
//! [`reproduce`] runs every experiment with the given parameters, writes one CSV per figure
//! (and a PNG when the font is available), and returns a [`Report`] whose rows are the paper's
//! value, ours and the difference.

use crate::experiments::{self as ex, Trace};
use crate::model::{Actuator, Diaphragm, Variant};
use crate::params::ActuatorParams;
use crate::plot::{self, Panel, Series};
use crate::stability;
use anyhow::{Context, Result};
use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

/// One row of the comparison table.
#[derive(Debug, Clone)]
pub struct Row {
    /// What is compared.
    pub item: String,
    /// The paper's value (as published, with unit).
    pub paper: String,
    /// Ours.
    pub ours: String,
    /// Difference (ours - paper, or relative), or "agrees"/"DIFFERS".
    pub difference: String,
}

/// What [`reproduce`] produced.
#[derive(Debug, Clone, Default)]
pub struct Report {
    /// The comparison table.
    pub rows: Vec<Row>,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Stable normal-force ranges per variant and diaphragm (text).
    pub stability: Vec<String>,
    /// Why PNGs were skipped, if they were.
    pub png_skipped: Option<String>,
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let w0 = self
            .rows
            .iter()
            .map(|r| r.item.len())
            .max()
            .unwrap_or(4)
            .max(4);
        let w1 = self
            .rows
            .iter()
            .map(|r| r.paper.len())
            .max()
            .unwrap_or(5)
            .max(5);
        let w2 = self
            .rows
            .iter()
            .map(|r| r.ours.len())
            .max()
            .unwrap_or(4)
            .max(4);
        writeln!(
            f,
            "| {:w0$} | {:w1$} | {:w2$} | difference |",
            "item", "paper", "ours"
        )?;
        writeln!(
            f,
            "|{}|{}|{}|------------|",
            "-".repeat(w0 + 2),
            "-".repeat(w1 + 2),
            "-".repeat(w2 + 2)
        )?;
        for r in &self.rows {
            writeln!(
                f,
                "| {:w0$} | {:w1$} | {:w2$} | {} |",
                r.item, r.paper, r.ours, r.difference
            )?;
        }
        writeln!(f)?;
        for s in &self.stability {
            writeln!(f, "{s}")?;
        }
        if let Some(s) = &self.png_skipped {
            writeln!(f, "PNG figures skipped: {s}")?;
        }
        Ok(())
    }
}

fn row(item: &str, paper: &str, ours: String, difference: String) -> Row {
    Row {
        item: item.into(),
        paper: paper.into(),
        ours,
        difference,
    }
}

fn rel(ours: f64, paper: f64) -> String {
    format!("{:+.1} % ", (ours / paper - 1.0) * 100.0)
}

fn write_csv(path: &Path, header: &[&str], rows: impl Iterator<Item = Vec<f64>>) -> Result<()> {
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
    );
    writeln!(f, "{}", header.join(","))?;
    for r in rows {
        let line: Vec<String> = r.iter().map(|v| format!("{v:.6}")).collect();
        writeln!(f, "{}", line.join(","))?;
    }
    f.flush()?;
    Ok(())
}

const TRACE_HEADER: [&str; 13] = [
    "t_s",
    "theta_ref_rad",
    "theta_rad",
    "omega_rad_s",
    "current_a",
    "torque_nm",
    "power_w",
    "voltage_v",
    "piston_mm",
    "piston_force_n",
    "normal_force_n",
    "force_cmd_n",
    "disturbance_n",
];

fn trace_rows(t: &Trace) -> impl Iterator<Item = Vec<f64>> + '_ {
    t.iter().map(|s| {
        vec![
            s.t,
            s.theta_ref,
            s.theta,
            s.omega,
            s.current,
            s.torque,
            s.power,
            s.voltage,
            s.piston_mm,
            s.piston_force,
            s.normal_force,
            s.force_cmd,
            s.disturbance,
        ]
    })
}

fn series(label: &str, t: &Trace, f: impl Fn(&ex::Sample) -> f64, w: (f64, f64)) -> Series {
    // decimate to <= ~2000 points for the PNG
    let pts: Vec<(f64, f64)> = t
        .iter()
        .filter(|s| s.t >= w.0 && s.t <= w.1)
        .map(|s| (s.t, f(s)))
        .collect();
    let k = (pts.len() / 2000).max(1);
    Series {
        label: label.into(),
        points: pts.into_iter().step_by(k).collect(),
    }
}

struct Out {
    dir: PathBuf,
    files: Vec<PathBuf>,
    png_error: Option<String>,
}

impl Out {
    fn csv(
        &mut self,
        name: &str,
        header: &[&str],
        rows: impl Iterator<Item = Vec<f64>>,
    ) -> Result<()> {
        let p = self.dir.join(name);
        write_csv(&p, header, rows)?;
        self.files.push(p);
        Ok(())
    }
    fn png(&mut self, name: &str, title: &str, x: &str, panels: &[Panel]) {
        if self.png_error.is_some() {
            return;
        }
        let p = self.dir.join(name);
        match plot::panels_png(&p, title, x, panels) {
            Ok(()) => self.files.push(p),
            Err(e) => self.png_error = Some(format!("{e:#}")),
        }
    }
}

/// Run everything and write `out_dir/fig13.csv` ... `fig20.csv`, the PNGs, `stability.csv`
/// and `table.md`.
// moved and split into the dct-paper crate (issue 10, step 6)
#[allow(clippy::too_many_lines)]
pub fn reproduce(out_dir: &Path, p: &ActuatorParams) -> Result<Report> {
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let mut out = Out {
        dir: out_dir.to_path_buf(),
        files: Vec::new(),
        png_error: None,
    };
    if let Err(e) = plot::ensure_font() {
        out.png_error = Some(format!("{e:#}"));
    }
    let mut rows = Vec::new();

    // ---- Fig. 13: aiding force vs lever angle, preload and arm ----
    let angles: Vec<f64> = (0..=60).map(|k| 0.3 * k as f64).collect();
    let preloads = [0.5, 0.75, 1.0, 1.25];
    let arms = [0.75, 1.0, 1.25];
    let aid = |pre: f64, arm: f64, deg: f64| {
        let mut s = p.spring.clone();
        s.preload_n *= pre;
        s.arm_m *= arm;
        Actuator::assist_spring_moment(&s, deg.to_radians()) / p.lever.arm_piston_m
    };
    let mut hdr = vec!["lever_angle_deg".to_string()];
    hdr.extend(
        preloads
            .iter()
            .map(|k| format!("aid_n_preload_{:.0}n", k * p.spring.preload_n)),
    );
    hdr.extend(
        arms.iter()
            .map(|k| format!("aid_n_arm_{:.1}mm", k * p.spring.arm_m * 1e3)),
    );
    let hdr_ref: Vec<&str> = hdr.iter().map(String::as_str).collect();
    out.csv(
        "fig13_aiding_force.csv",
        &hdr_ref,
        angles.iter().map(|&a| {
            let mut r = vec![a];
            r.extend(preloads.iter().map(|&k| aid(k, 1.0, a)));
            r.extend(arms.iter().map(|&k| aid(1.0, k, a)));
            r
        }),
    )?;
    let mk = |f: &dyn Fn(f64) -> f64| angles.iter().map(|&a| (a, f(a))).collect::<Vec<_>>();
    out.png(
        "fig13_aiding_force.png",
        "Fig. 13: equivalent aiding force at the piston",
        "lever angle (deg)",
        &[
            Panel {
                y_label: "aiding force (N), preload".into(),
                series: preloads
                    .iter()
                    .map(|&k| Series {
                        label: format!("preload {:.0} N", k * p.spring.preload_n),
                        points: mk(&|a| aid(k, 1.0, a)),
                    })
                    .collect(),
            },
            Panel {
                y_label: "aiding force (N), spring arm".into(),
                series: arms
                    .iter()
                    .map(|&k| Series {
                        label: format!("arm {:.1} mm", k * p.spring.arm_m * 1e3),
                        points: mk(&|a| aid(1.0, k, a)),
                    })
                    .collect(),
            },
        ],
    );
    let grows = aid(1.0, 1.0, 10.0) > aid(1.0, 1.0, 5.0)
        && aid(1.25, 1.0, 10.0) > aid(1.0, 1.0, 10.0)
        && aid(1.0, 1.25, 10.0) > aid(1.0, 1.0, 10.0);
    rows.push(row(
        "Fig13 aiding force grows with angle, preload, arm",
        "yes",
        if grows { "yes".into() } else { "no".into() },
        if grows {
            "agrees".into()
        } else {
            "DIFFERS".into()
        },
    ));

    // ---- Figs. 14-16: step responses ----
    let mut steps = Vec::new();
    for d in [Diaphragm::Upward, Diaphragm::Downward] {
        let with = ex::step_response(p, Variant::ForceAided, d);
        let without = ex::step_response(p, Variant::NoSpring, d);
        steps.push((d, with, without));
    }
    for (d, with, without) in &steps {
        let (fig, name) = match d {
            Diaphragm::Upward => (14, "upward"),
            Diaphragm::Downward => (15, "downward"),
        };
        out.csv(
            &format!("fig{fig}_step_{name}.csv"),
            &TRACE_HEADER,
            trace_rows(&with.trace),
        )?;
        let w = (0.0, 0.4);
        let t = &with.trace;
        out.png(
            &format!("fig{fig}_step_{name}.png"),
            &format!("Fig. {fig}: 36 rad step, force-aided, {name} diaphragm"),
            "time (s)",
            &[
                Panel {
                    y_label: "motor angle (rad)".into(),
                    series: vec![
                        series("reference", t, |s| s.theta_ref, w),
                        series("angle", t, |s| s.theta, w),
                    ],
                },
                Panel {
                    y_label: "current (A)".into(),
                    series: vec![series("", t, |s| s.current, w)],
                },
                Panel {
                    y_label: "speed (rad/s)".into(),
                    series: vec![series("", t, |s| s.omega, w)],
                },
                Panel {
                    y_label: "piston force (N)".into(),
                    series: vec![series("", t, |s| s.piston_force, w)],
                },
                Panel {
                    y_label: "normal force (N)".into(),
                    series: vec![series("", t, |s| s.normal_force, w)],
                },
            ],
        );
        let _ = without;
    }
    {
        let hdr = [
            "t_s",
            "ref_rad",
            "up_with_rad",
            "up_without_rad",
            "down_with_rad",
            "down_without_rad",
        ];
        let n = steps[0].1.trace.len();
        out.csv(
            "fig16_with_without_spring.csv",
            &hdr,
            (0..n).map(|k| {
                vec![
                    steps[0].1.trace[k].t,
                    ex::STEP_TARGET_RAD,
                    steps[0].1.trace[k].theta,
                    steps[0].2.trace[k].theta,
                    steps[1].1.trace[k].theta,
                    steps[1].2.trace[k].theta,
                ]
            }),
        )?;
        let w = (0.0, 0.4);
        let panel = |k: usize, name: &str| Panel {
            y_label: format!("motor angle (rad), {name}"),
            series: vec![
                series("command", &steps[k].1.trace, |s| s.theta_ref, w),
                series("with spring", &steps[k].1.trace, |s| s.theta, w),
                series("without spring", &steps[k].2.trace, |s| s.theta, w),
            ],
        };
        out.png(
            "fig16_with_without_spring.png",
            "Fig. 16: response with and without the assist spring",
            "time (s)",
            &[panel(0, "upward"), panel(1, "downward")],
        );
    }
    let paper_times = [(160.0, 205.0, 24.0), (180.0, 220.0, 19.0)];
    for ((d, with, without), (pw, pwo, pred)) in steps.iter().zip(paper_times) {
        let tw = with.response_time_s.map_or(f64::NAN, |t| t * 1e3);
        let two = without.response_time_s.map_or(f64::NAN, |t| t * 1e3);
        let red = (1.0 - tw / two) * 100.0;
        let n = d.name();
        rows.push(row(
            &format!("step response with spring, {n} (ms)"),
            &format!("{pw:.0}"),
            format!("{tw:.1}"),
            rel(tw, pw),
        ));
        rows.push(row(
            &format!("step response without spring, {n} (ms)"),
            &format!("{pwo:.0}"),
            format!("{two:.1}"),
            rel(two, pwo),
        ));
        rows.push(row(
            &format!("reduction by the spring, {n} (%)"),
            &format!("{pred:.0}"),
            format!("{red:.1}"),
            format!("{:+.1} points", red - pred),
        ));
        rows.push(row(
            &format!("current at the 8 A limit during the step, {n}"),
            "8 A (saturates)",
            format!(
                "peak {:.2} A, {:.0} ms at limit",
                with.peak_current_a,
                with.time_at_limit_s * 1e3
            ),
            format!("{:+.2} A", with.peak_current_a - p.supply.current_limit_a),
        ));
        rows.push(row(
            &format!("normal force at 36 rad, {n} (N)"),
            "3000",
            format!("{:.0}", with.final_normal_force_n),
            rel(with.final_normal_force_n, 3000.0),
        ));
    }

    // ---- Figs. 17-18: engagement / disengagement torque ----
    for (fig, d) in [(17, Diaphragm::Upward), (18, Diaphragm::Downward)] {
        let with = ex::engagement(p, Variant::ForceAided, d);
        let without = ex::engagement(p, Variant::NoSpring, d);
        let n = d.name();
        out.csv(
            &format!("fig{fig}_engagement_{n}.csv"),
            &[
                "t_s",
                "force_cmd_n",
                "normal_with_n",
                "normal_without_n",
                "torque_with_nm",
                "torque_without_nm",
            ],
            with.iter().zip(without.iter()).map(|(a, b)| {
                vec![
                    a.t,
                    a.force_cmd,
                    a.normal_force,
                    b.normal_force,
                    a.torque,
                    b.torque,
                ]
            }),
        )?;
        let (we, wd) = (ex::ENGAGE_WINDOW, ex::DISENGAGE_WINDOW);
        out.png(
            &format!("fig{fig}_engagement_{n}.png"),
            &format!("Fig. {fig}: engagement 0-1000-3000 N and disengagement, {n} diaphragm"),
            "time (s)",
            &[
                Panel {
                    y_label: "(a) normal force, engage (N)".into(),
                    series: vec![
                        series("command", &with, |s| s.force_cmd, we),
                        series("with spring", &with, |s| s.normal_force, we),
                        series("without spring", &without, |s| s.normal_force, we),
                    ],
                },
                Panel {
                    y_label: "(b) normal force, release (N)".into(),
                    series: vec![
                        series("command", &with, |s| s.force_cmd, wd),
                        series("with spring", &with, |s| s.normal_force, wd),
                        series("without spring", &without, |s| s.normal_force, wd),
                    ],
                },
                Panel {
                    y_label: "(c) motor torque, engage (N m)".into(),
                    series: vec![
                        series("with spring", &with, |s| s.torque, we),
                        series("without spring", &without, |s| s.torque, we),
                    ],
                },
                Panel {
                    y_label: "(d) motor torque, release (N m)".into(),
                    series: vec![
                        series("with spring", &with, |s| s.torque, wd),
                        series("without spring", &without, |s| s.torque, wd),
                    ],
                },
            ],
        );
        let se = ex::torque_saving(&with, &without, we) * 100.0;
        let sd = ex::torque_saving(&with, &without, wd) * 100.0;
        rows.push(row(
            &format!("motor torque saving, engagement, {n} (%)"),
            "30",
            format!("{se:.1}"),
            format!("{:+.1} points", se - 30.0),
        ));
        rows.push(row(
            &format!("motor torque saving, disengagement, {n} (%)"),
            "30",
            format!("{sd:.1}"),
            format!("{:+.1} points", sd - 30.0),
        ));
        let d1 = ex::mean_abs_torque(&without, ex::PLATEAU_1000)
            - ex::mean_abs_torque(&with, ex::PLATEAU_1000);
        let d3 = ex::mean_abs_torque(&without, ex::PLATEAU_3000)
            - ex::mean_abs_torque(&with, ex::PLATEAU_3000);
        rows.push(row(
            &format!("torque saved at 1000 N / 3000 N, {n} (mN m)"),
            "grows with force",
            format!("{:.1} / {:.1}", d1 * 1e3, d3 * 1e3),
            if d3 > d1 && d1 > 0.0 {
                "agrees".into()
            } else {
                "DIFFERS".into()
            },
        ));
    }

    // ---- Figs. 19-20: disturbance ----
    for (fig, d) in [(19, Diaphragm::Upward), (20, Diaphragm::Downward)] {
        let fa = ex::disturbance(p, Variant::ForceAided, d);
        let exi = ex::disturbance(p, Variant::ExistingProduction, d);
        let n = d.name();
        out.csv(
            &format!("fig{fig}_disturbance_{n}.csv"),
            &[
                "t_s",
                "disturbance_n",
                "fa_normal_n",
                "fa_theta_rad",
                "fa_current_a",
                "ex_normal_n",
                "ex_theta_rad",
                "ex_current_a",
            ],
            fa.trace.iter().zip(exi.trace.iter()).map(|(a, b)| {
                vec![
                    a.t,
                    a.disturbance,
                    a.normal_force,
                    a.theta,
                    a.current,
                    b.normal_force,
                    b.theta,
                    b.current,
                ]
            }),
        )?;
        let w = (0.0, ex::DISTURBANCE_DURATION_S);
        out.png(
            &format!("fig{fig}_disturbance_{n}.png"),
            &format!("Fig. {fig}: piston disturbance, {n} diaphragm"),
            "time (s)",
            &[
                Panel {
                    y_label: "(a) disturbance (N)".into(),
                    series: vec![series("", &fa.trace, |s| s.disturbance, w)],
                },
                Panel {
                    y_label: "(b) normal force (N)".into(),
                    series: vec![
                        series("force-aided + PID", &fa.trace, |s| s.normal_force, w),
                        series("existing + PID", &exi.trace, |s| s.normal_force, w),
                    ],
                },
                Panel {
                    y_label: "(c) motor angle (rad)".into(),
                    series: vec![
                        series("force-aided + PID", &fa.trace, |s| s.theta, w),
                        series("existing + PID", &exi.trace, |s| s.theta, w),
                    ],
                },
            ],
        );
        let paper_ex = if d == Diaphragm::Upward {
            "recovers"
        } else {
            "loses equilibrium"
        };
        let verdict = |r: &ex::DisturbanceResult| {
            if r.recovered {
                "recovers".to_string()
            } else {
                "loses equilibrium".to_string()
            }
        };
        rows.push(row(
            &format!("disturbance, force-aided + PID, {n}"),
            "recovers",
            verdict(&fa),
            if fa.recovered {
                "agrees".into()
            } else {
                "DIFFERS".into()
            },
        ));
        let ex_ok = exi.recovered == (d == Diaphragm::Upward);
        rows.push(row(
            &format!("disturbance, existing + PID, {n}"),
            paper_ex,
            format!(
                "{} (final {:.0} N of {:.0} N)",
                verdict(&exi),
                exi.final_force_n,
                exi.equilibrium_force_n
            ),
            if ex_ok {
                "agrees".into()
            } else {
                "DIFFERS".into()
            },
        ));
    }

    // ---- stability scan ----
    let mut stab_lines = Vec::new();
    let mut stab_rows: Vec<Vec<f64>> = Vec::new();
    let mut stab_panels = Vec::new();
    for (di, d) in [Diaphragm::Upward, Diaphragm::Downward]
        .into_iter()
        .enumerate()
    {
        let mut panel = Panel {
            y_label: format!("max Re(eig) (1/s), {}", d.name()),
            series: Vec::new(),
        };
        for (vi, v) in [
            Variant::ForceAided,
            Variant::NoSpring,
            Variant::ExistingProduction,
        ]
        .into_iter()
        .enumerate()
        {
            let pts = stability::scan(p, v, d);
            let ranges = stability::stable_force_ranges(&pts);
            let unstable = pts
                .iter()
                .filter(|e| !e.stable() && e.normal_force_n > 0.0)
                .count();
            let txt: Vec<String> = ranges
                .iter()
                .map(|(a, b)| format!("{a:.0}-{b:.0} N"))
                .collect();
            stab_lines.push(format!(
                "stability {:<11} {:<8}: stable at {} ({} of {} equilibria with force > 0 unstable)",
                v.name(),
                d.name(),
                if txt.is_empty() { "none".to_string() } else { txt.join(", ") },
                unstable,
                pts.iter().filter(|e| e.normal_force_n > 0.0).count()
            ));
            for e in &pts {
                stab_rows.push(vec![
                    vi as f64,
                    di as f64,
                    e.motor_angle_rad,
                    e.lever_angle_rad,
                    e.piston_mm,
                    e.normal_force_n,
                    e.max_real,
                ]);
            }
            let mut pts_sorted: Vec<(f64, f64)> = pts
                .iter()
                .map(|e| (e.piston_mm, e.max_real.clamp(-200.0, 200.0)))
                .collect();
            pts_sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
            panel.series.push(Series {
                label: v.name().into(),
                points: pts_sorted,
            });
        }
        stab_panels.push(panel);
        // agreement at the disturbance-test equilibrium
        for v in [Variant::ForceAided, Variant::ExistingProduction] {
            let awc = crate::ActuatorWithController::new(p.clone(), v, d);
            let (th, phi) = ex::equilibrium_for_force(&awc, ex::disturbance_equilibrium_force(p));
            let e = stability::linearise(awc.actuator(), th, phi);
            let r = ex::disturbance(p, v, d);
            let agree = e.stable() == r.recovered;
            rows.push(row(
                &format!(
                    "eigenvalues at the {:.0} N equilibrium, {} {}",
                    ex::disturbance_equilibrium_force(p),
                    v.name(),
                    d.name()
                ),
                if v == Variant::ExistingProduction && d == Diaphragm::Downward {
                    "unstable"
                } else {
                    "stable"
                },
                format!(
                    "max Re = {:.1} 1/s{}",
                    e.max_real,
                    r.growth_rate_per_s.map_or(String::new(), |g| format!(
                        ", time-domain growth {g:.1} 1/s"
                    ))
                ),
                if agree {
                    "agrees with time domain".into()
                } else {
                    "DISAGREES with time domain".into()
                },
            ));
        }
    }
    out.csv(
        "stability.csv",
        &[
            "variant(0=fa,1=nospring,2=existing)",
            "diaphragm(0=up,1=down)",
            "motor_angle_rad",
            "lever_angle_rad",
            "piston_mm",
            "normal_force_n",
            "max_real_eig_per_s",
        ],
        stab_rows.into_iter(),
    )?;
    out.png(
        "stability.png",
        "Largest real part of the closed-loop eigenvalues (clipped to +-200)",
        "piston travel (mm)",
        &stab_panels,
    );

    let report = Report {
        rows,
        files: Vec::new(),
        stability: stab_lines,
        png_skipped: out.png_error.clone(),
    };
    let table = out.dir.join("table.md");
    std::fs::write(&table, report.to_string())
        .with_context(|| format!("writing {}", table.display()))?;
    out.files.push(table);
    Ok(Report {
        files: out.files,
        ..report
    })
}
