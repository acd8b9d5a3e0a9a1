//! A test-only fault for the retry rule's demonstration (issue 14): a plant that goes silent
//! once in three runs, a product fault no stall explains, which the vcan0 tests must fail on
//! and never retry away. Off unless `DCT_TEST_DROP_PLANT=FILE` is set: each start of the
//! plant adds one to the count in FILE (created at 0), and every third start (count 3, 6, ...)
//! the plant sends no frame from 5 s after it first ran for 200 ms. Nothing else changes:
//! the core still computes, only its frames are not sent. No user sets this variable; the
//! `plant` binary logs a warning when it does.
use dct_core::{Event, Frame, Node, Timestamp};
use std::path::Path;
use std::time::Duration;

/// The environment variable that arms the fault.
pub const ENV: &str = "DCT_TEST_DROP_PLANT";
const EVERY: u64 = 3;
const AFTER: Duration = Duration::from_secs(5);
const SILENT: Duration = Duration::from_millis(200);

/// Counts this start in `file`; whether this run is one that drops its frames, and the count.
pub fn this_run_drops(file: &Path) -> std::io::Result<(bool, u64)> {
    let n = match std::fs::read_to_string(file) {
        Ok(t) => t.trim().parse::<u64>().unwrap_or(0),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => 0,
        Err(e) => return Err(e),
    } + 1;
    std::fs::write(file, format!("{n}\n"))?;
    Ok((n % EVERY == 0, n))
}

/// `inner`, silent for [`SILENT`] from [`AFTER`] after its first call.
pub struct Silenced<N> {
    inner: N,
    first: Option<Timestamp>,
    now: Timestamp,
}

impl<N> Silenced<N> {
    pub fn new(inner: N) -> Self {
        Silenced {
            inner,
            first: None,
            now: Duration::ZERO,
        }
    }

    fn at(&mut self, now: Timestamp) {
        self.first.get_or_insert(now);
        self.now = now;
    }

    fn silent(&self) -> bool {
        self.first.is_some_and(|f| {
            let t = self.now.saturating_sub(f);
            (AFTER..AFTER + SILENT).contains(&t)
        })
    }
}

impl<N: Node> Node for Silenced<N> {
    fn handle_frame(&mut self, now: Timestamp, frame: &Frame) {
        self.at(now);
        self.inner.handle_frame(now, frame);
    }

    fn handle_timeout(&mut self, now: Timestamp) {
        self.at(now);
        self.inner.handle_timeout(now);
    }

    fn poll_transmit(&mut self) -> Option<Frame> {
        let frame = self.inner.poll_transmit();
        if self.silent() {
            // Drain the core's queue: the frames of the silent window are lost.
            while self.inner.poll_transmit().is_some() {}
            return None;
        }
        frame
    }

    fn poll_timeout(&self) -> Option<Timestamp> {
        self.inner.poll_timeout()
    }

    fn poll_event(&mut self) -> Option<Event> {
        self.inner.poll_event()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_third_start_drops() {
        let f = std::env::temp_dir().join(format!("dct-drop-{}", std::process::id()));
        let _ = std::fs::remove_file(&f);
        let runs: Vec<bool> = (0..6)
            .map(|_| this_run_drops(&f).expect("file").0)
            .collect();
        assert_eq!(runs, [false, false, true, false, false, true]);
        let _ = std::fs::remove_file(&f);
    }
}
