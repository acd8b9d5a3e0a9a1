//! The candump `-l` log format: `(seconds.micros) iface ID#DATA`, one frame a line.
//!
//! Written by `candump -l`/`-L`, read by canplayer and by `cantools decode`. Logs of
//! single-process runs carry virtual time (seconds since the start of the run).
use crate::{Frame, Timestamp};
pub use dct_core::format_frame;
use std::io::{self, Write};

/// One log line, newline included.
pub fn format_line(t: Timestamp, iface: &str, f: &Frame) -> String {
    format!(
        "({:010}.{:06}) {} {}\n",
        t.as_secs(),
        t.subsec_micros(),
        iface,
        format_frame(f)
    )
}

/// Writes frames to a candump log.
pub struct LogWriter<W: Write> {
    out: W,
    iface: String,
    frames: u64,
}

impl<W: Write> LogWriter<W> {
    pub fn new(out: W, iface: &str) -> Self {
        LogWriter {
            out,
            iface: iface.to_string(),
            frames: 0,
        }
    }
    pub fn write(&mut self, t: Timestamp, f: &Frame) -> io::Result<()> {
        self.frames += 1;
        self.out
            .write_all(format_line(t, &self.iface, f).as_bytes())
    }
    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn lines_look_like_candump() {
        let f = Frame::standard(0x110, &[0xde, 0xad, 0x01]).unwrap();
        let line = format_line(Duration::from_micros(12_345_678), "vcan0", &f);
        assert_eq!(line, "(0000000012.345678) vcan0 110#DEAD01\n");
        let e = <Frame as embedded_can::Frame>::new(dct_core::extended_id(0x1234567).unwrap(), &[])
            .unwrap();
        assert_eq!(format_frame(&e), "01234567#");
    }
}
