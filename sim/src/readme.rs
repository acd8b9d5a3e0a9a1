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
