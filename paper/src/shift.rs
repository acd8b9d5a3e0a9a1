//! The paper's Figures 21 and 22: the 1 -> 2 upshift at 25 % throttle in closed loop
//! (`dct_sim::paper`: the TCU core and the paper plant, stepped together in virtual time),
//! with and without the assist spring, written as CSV (and PNG when the font is there).

use crate::plot::{panels_png, Panel, Series};
use anyhow::{Context, Result};
use dct_sim::paper::{run_both, summarise, Sample, Summary, Trace};
use std::io::Write;
use std::ops::Range;
use std::path::Path;

/// Writes Figures 21 and 22 (CSV, and PNG when the font is there) into `dir`, and
/// returns the summary. The window is 0.3 s before the fill to 0.5 s after the shift.
pub fn write_figures(dir: &Path) -> Result<Summary> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let (with, without) = run_both()?;
    let sum = summarise(&with, &without).context("the 1 -> 2 shift did not complete")?;
    let t0 = sum.times.fill - 0.3;
    let t1 = sum.times.done + 0.5;
    let r = with.window(t0, t1);
    write_fig21_csv(dir, &with, r.clone())?;
    let (rw, rn) = write_fig22_csv(dir, &with, &without, &sum)?;
    let png = plot_fig21(dir, &with, &sum, r)
        .and_then(|()| plot_fig22(dir, &with, &without, &sum, rw, rn));
    if let Err(e) = png {
        eprintln!("PNGs not written: {e:#}");
    }
    Ok(sum)
}

/// Figure 21: motor position (and command), current, speed of both actuators; normal
/// forces; engine and clutch (input shaft) speeds; output torque; plus the phase and
/// the comfort-filtered acceleration and jerk, over the samples `r`.
fn write_fig21_csv(dir: &Path, with: &Trace, r: Range<usize>) -> Result<()> {
    let acc = with.comfort_acceleration();
    let jerk = with.jerk();
    let p21 = dir.join("fig21_upshift.csv");
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(&p21).with_context(|| format!("creating {}", p21.display()))?,
    );
    writeln!(
        f,
        "t_s,phase,angle_ref1_rad,angle1_rad,angle_ref2_rad,angle2_rad,current1_a,current2_a,\
         speed1_rad_s,speed2_rad_s,force1_n,force2_n,engine_rpm,input1_rpm,input2_rpm,\
         engine_torque_nm,clutch1_torque_nm,clutch2_torque_nm,output_torque_nm,vehicle_kmh,\
         accel_filtered_m_s2,jerk_m_s3"
    )?;
    for i in r {
        let s = &with.samples[i];
        writeln!(
            f,
            "{:.3},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.3},{:.3},{:.2},{:.2},{:.2},{:.2},\
             {:.2},{:.2},{:.2},{:.2},{:.2},{:.4},{:.4},{:.3}",
            s.t,
            s.phase,
            s.angle_ref_rad[0],
            s.angle_rad[0],
            s.angle_ref_rad[1],
            s.angle_rad[1],
            s.current_a[0],
            s.current_a[1],
            s.speed_rad_s[0],
            s.speed_rad_s[1],
            s.normal_force_n[0],
            s.normal_force_n[1],
            s.engine_rpm,
            s.input_rpm[0],
            s.input_rpm[1],
            s.engine_torque_nm,
            s.clutch_torque_nm[0],
            s.clutch_torque_nm[1],
            s.output_torque_nm,
            s.vehicle_mps * 3.6,
            acc[i],
            jerk[i]
        )?;
    }
    f.flush()?;
    Ok(())
}

/// Figure 22: the on-coming motor's power with and without the spring, each against
/// the time since its own fill started. Returns the two sample windows it used.
fn write_fig22_csv(
    dir: &Path,
    with: &Trace,
    without: &Trace,
    sum: &Summary,
) -> Result<(Range<usize>, Range<usize>)> {
    let p22 = dir.join("fig22_motor_power.csv");
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(&p22).with_context(|| format!("creating {}", p22.display()))?,
    );
    writeln!(
        f,
        "t_from_fill_s,power_with_spring_w,power_without_spring_w,force_with_spring_n,\
         force_without_spring_n"
    )?;
    let (fw, fn_) = (sum.times.fill, sum.times_no_spring.fill);
    let span = (sum.times.done - fw).max(sum.times_no_spring.done - fn_) + 0.3;
    let (rw, rn) = (
        with.window(fw - 0.1, fw + span),
        without.window(fn_ - 0.1, fn_ + span),
    );
    for (a, b) in with.samples[rw.clone()]
        .iter()
        .zip(&without.samples[rn.clone()])
    {
        writeln!(
            f,
            "{:.3},{:.3},{:.3},{:.2},{:.2}",
            a.t - fw,
            a.electrical_w[1],
            b.electrical_w[1],
            a.normal_force_n[1],
            b.normal_force_n[1]
        )?;
    }
    f.flush()?;
    Ok((rw, rn))
}

fn plot_fig21(dir: &Path, with: &Trace, sum: &Summary, r: Range<usize>) -> Result<()> {
    let jerk = with.jerk();
    let acc = with.comfort_acceleration();
    let series = |label: &str, f: &dyn Fn(&Sample) -> f64| Series {
        label: label.to_string(),
        points: with.samples[r.clone()]
            .iter()
            .map(|x| (x.t, f(x)))
            .collect(),
    };
    let indexed = |label: &str, v: &[f64], scale: f64| Series {
        label: label.to_string(),
        points: r
            .clone()
            .map(|i| (with.samples[i].t, v[i] * scale))
            .collect(),
    };
    let panels = vec![
        Panel {
            y_label: "motor angle [rad]".into(),
            series: vec![
                series("clutch 1", &|x| x.angle_rad[0]),
                series("clutch 2", &|x| x.angle_rad[1]),
                series("clutch 2 command", &|x| x.angle_ref_rad[1]),
            ],
        },
        Panel {
            y_label: "motor current [A]".into(),
            series: vec![
                series("clutch 1", &|x| x.current_a[0]),
                series("clutch 2", &|x| x.current_a[1]),
            ],
        },
        Panel {
            y_label: "motor speed [rad/s]".into(),
            series: vec![
                series("clutch 1", &|x| x.speed_rad_s[0]),
                series("clutch 2", &|x| x.speed_rad_s[1]),
            ],
        },
        Panel {
            y_label: "normal force [N]".into(),
            series: vec![
                series("clutch 1", &|x| x.normal_force_n[0]),
                series("clutch 2", &|x| x.normal_force_n[1]),
            ],
        },
        Panel {
            y_label: "speed [rpm]".into(),
            series: vec![
                series("engine", &|x| x.engine_rpm),
                series("clutch 1 (shaft 1)", &|x| x.input_rpm[0]),
                series("clutch 2 (shaft 2)", &|x| x.input_rpm[1]),
            ],
        },
        Panel {
            y_label: "output torque [Nm]".into(),
            series: vec![series("half shafts", &|x| x.output_torque_nm)],
        },
        Panel {
            y_label: "accel [m/s^2], jerk/10 [m/s^3]".into(),
            series: vec![
                indexed("acceleration (10 Hz)", &acc, 1.0),
                indexed("jerk / 10", &jerk, 0.1),
                series("phase (1 fill .. 4 end)", &|x| f64::from(x.phase)),
            ],
        },
    ];
    let t = &sum.times;
    panels_png(
        &dir.join("fig21_upshift.png"),
        &format!(
            "Fig. 21: 1 -> 2 upshift at 25 % throttle (fill {:.2} s, torque {:.2} s, inertia {:.2} s)",
            t.fill_s(),
            t.torque_s(),
            t.inertia_s()
        ),
        "time [s]",
        &panels,
    )
}

fn plot_fig22(
    dir: &Path,
    with: &Trace,
    without: &Trace,
    sum: &Summary,
    rw: Range<usize>,
    rn: Range<usize>,
) -> Result<()> {
    let pw = |tr: &Trace, r: Range<usize>, t0: f64, label: &str| Series {
        label: label.to_string(),
        points: tr.samples[r]
            .iter()
            .map(|x| (x.t - t0, x.electrical_w[1]))
            .collect(),
    };
    let panels = vec![Panel {
        y_label: "on-coming motor power u i [W]".into(),
        series: vec![
            pw(with, rw, sum.times.fill, "with spring"),
            pw(without, rn, sum.times_no_spring.fill, "without spring"),
        ],
    }];
    panels_png(
        &dir.join("fig22_motor_power.png"),
        &format!(
            "Fig. 22: on-coming motor power, mean |P| {:.1} W vs {:.1} W ({:.0} % lower)",
            sum.mean_power_w,
            sum.mean_power_no_spring_w,
            100.0 * sum.power_saving()
        ),
        "time from the start of the fill [s]",
        &panels,
    )
}
