//! `dct_paper::shift::write_figures` writes both shift figures' CSVs from one closed-loop
//! run per variant (the numbers themselves are checked in `sim/tests/paper_shift.rs`).

#[test]
fn write_figures_writes_fig21_and_fig22() {
    let dir = std::env::temp_dir().join(format!("dct-paper-shift-{}", std::process::id()));
    let sum = match dct_paper::shift::write_figures(&dir) {
        Ok(s) => s,
        Err(e) => panic!("write_figures failed: {e:#}"),
    };
    assert!(sum.times.shift_s() > 0.0);
    for (name, header) in [
        ("fig21_upshift.csv", "t_s,phase,"),
        ("fig22_motor_power.csv", "t_from_fill_s,"),
    ] {
        let text = std::fs::read_to_string(dir.join(name)).unwrap_or_default();
        assert!(
            text.starts_with(header),
            "{name}: {:?}",
            text.lines().next()
        );
        assert!(
            text.lines().count() > 100,
            "{name}: {} lines",
            text.lines().count()
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
