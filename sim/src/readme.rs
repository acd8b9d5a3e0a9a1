//! README tables generated from fresh runs (issue 14): a test renders the table from the
//! runs it checks, and this compares it with the README's block between two markers, or,
//! with `DCT_UPDATE_README` set, writes it there. The tests of this crate
//! (`tests/drive.rs`) and of dct-paper (`tests/readme_table.rs`) share it.

/// The README's text between the `begin` and `end` markers must be `fresh`; panics (the
/// calling test fails) when it is not, naming `regenerate`, the command that rewrites
/// it. With `DCT_UPDATE_README` set it writes `fresh` there instead.
pub fn check_generated_block(readme: &str, begin: &str, end: &str, fresh: &str, regenerate: &str) {
    let text = std::fs::read_to_string(readme).unwrap_or_else(|e| panic!("{readme}: {e}"));
    let start = text
        .find(begin)
        .unwrap_or_else(|| panic!("{readme}: no marker {begin:?}"))
        + begin.len();
    let len = text[start..]
        .find(end)
        .unwrap_or_else(|| panic!("{readme}: no marker {end:?} after {begin:?}"));
    if std::env::var_os("DCT_UPDATE_README").is_some() {
        let updated = format!("{}{fresh}{}", &text[..start], &text[start + len..]);
        std::fs::write(readme, updated).unwrap_or_else(|e| panic!("{readme}: {e}"));
        return;
    }
    assert_eq!(
        &text[start..start + len],
        fresh,
        "{readme}: the table between {begin:?} and {end:?} is not what a fresh run gives; regenerate it with {regenerate}"
    );
}

/// The number the README gives right after `anchor`, its line breaks and runs of spaces
/// read as one space (a re-wrapped paragraph keeps its figures); panics when the README
/// has no such number. For the prose figures a test compares with its fresh run.
pub fn number_after(anchor: &str) -> f64 {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md");
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let text = text.split_whitespace().collect::<Vec<_>>().join(" ");
    let anchor = anchor.split_whitespace().collect::<Vec<_>>().join(" ");
    let (_, rest) = text
        .split_once(anchor.as_str())
        .unwrap_or_else(|| panic!("README: no {anchor:?}"));
    let word = rest.trim_start().split(' ').next().unwrap_or_default();
    word.trim_end_matches([',', ';', ')'])
        .parse()
        .unwrap_or_else(|_| panic!("README: {word:?} after {anchor:?} is no number"))
}

/// Fails the calling test unless the README's figure after `anchor` ([`number_after`])
/// is within `tolerance` of `measured`, what the test's fresh run gives.
#[track_caller]
pub fn assert_figure(anchor: &str, measured: f64, tolerance: f64) {
    let said = number_after(anchor);
    assert!(
        (said - measured).abs() < tolerance,
        "README: {said} after {anchor:?}; this run {measured}"
    );
}
