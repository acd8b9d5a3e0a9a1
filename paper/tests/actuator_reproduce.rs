//! The reproduction command's library function writes every figure's CSV and a table in which
//! every qualitative row agrees with the paper.

use dct_actuator::ActuatorParams;
use dct_paper::actuator as paper;

#[test]
fn reproduce_writes_all_figures_and_the_table_agrees() {
    let dir = std::env::temp_dir().join(format!("dct-paper-actuator-{}", std::process::id()));
    let report = paper::reproduce(&dir, &ActuatorParams::default());
    let report = match report {
        Ok(r) => r,
        Err(e) => panic!("reproduce failed: {e:#}"),
    };
    for name in [
        "fig13_aiding_force.csv",
        "fig14_step_upward.csv",
        "fig15_step_downward.csv",
        "fig16_with_without_spring.csv",
        "fig17_engagement_upward.csv",
        "fig18_engagement_downward.csv",
        "fig19_disturbance_upward.csv",
        "fig20_disturbance_downward.csv",
        "stability.csv",
        "table.md",
    ] {
        let p = dir.join(name);
        let len = std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0);
        assert!(len > 100, "{} missing or empty", p.display());
    }
    if report.png_skipped.is_none() {
        assert!(dir.join("fig14_step_upward.png").exists());
    }
    for r in &report.rows {
        assert!(
            !r.difference.contains("DIFFERS") && !r.difference.contains("DISAGREES"),
            "{}: paper {}, ours {}",
            r.item,
            r.paper,
            r.ours
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
