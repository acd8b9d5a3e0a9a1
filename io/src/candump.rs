//! The candump `-l` log format: `(seconds.micros) iface ID#DATA`, one frame a line.
//!
//! Written by `candump -l`/`-L`, read by canplayer and by `cantools decode`. Logs of
//! single-process runs carry virtual time (seconds since the start of the run).
//! [`LogReader`] reads them back with the rules of `tools/dct_tools/candump.py`, so the
//! Rust and the Python analysers see the same frames of the same log.
use crate::{Frame, Timestamp};
pub use dct_core::format_frame;
use embedded_can::{ExtendedId, Id, StandardId};
use std::io::{self, BufRead, Write};
use std::time::Duration;

/// One log line, newline included.
pub fn format_line(t: Timestamp, iface: &str, f: &Frame) -> String {
    let mut s = String::with_capacity(64);
    push_line(&mut s, t, iface, f);
    s
}

/// Appends [`format_line`]'s text to `s`.
fn push_line(s: &mut String, t: Timestamp, iface: &str, f: &Frame) {
    // `format!("({:010}.{:06}) ", ..)` by hand, into one buffer pushed at once: the
    // formatting machinery cost about 1100 instructions a line, a tenth of a `dct-sim`
    // launch (callgrind).
    let mut buf = [0u8; 32]; // "(" + up to 20 digits + "." + 6 + ") "
    let mut n = 0;
    buf[n] = b'(';
    n += 1;
    n += put_decimal(&mut buf[n..], t.as_secs(), 10);
    buf[n] = b'.';
    n += 1;
    n += put_decimal(&mut buf[n..], u64::from(t.subsec_micros()), 6);
    buf[n..n + 2].copy_from_slice(b") ");
    n += 2;
    // Only ASCII digits and punctuation were written.
    s.push_str(std::str::from_utf8(&buf[..n]).unwrap_or_default());
    s.push_str(iface);
    s.push(' ');
    dct_core::push_frame(s, f);
    s.push('\n');
}

/// Writes `v` in decimal, zero-padded to at least `width` digits (as `{:0width$}`), at
/// the start of `out`; returns how many bytes (`out` holds at least 20 and `width`).
fn put_decimal(out: &mut [u8], mut v: u64, width: usize) -> usize {
    let mut digits = [0u8; 20]; // u64::MAX has 20, least significant first
    let mut n = 0;
    loop {
        digits[n] = b'0' + (v % 10) as u8;
        n += 1;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    let len = n.max(width);
    out[..len - n].fill(b'0');
    for (o, d) in out[len - n..len].iter_mut().zip(digits[..n].iter().rev()) {
        *o = *d;
    }
    len
}

/// Writes frames to a candump log.
pub struct LogWriter<W: Write> {
    out: W,
    iface: String,
    frames: u64,
    /// The line being written, kept for the next: no allocation per frame.
    line: String,
}

impl<W: Write> LogWriter<W> {
    pub fn new(out: W, iface: &str) -> Self {
        LogWriter {
            out,
            iface: iface.to_string(),
            frames: 0,
            line: String::with_capacity(64),
        }
    }
    pub fn write(&mut self, t: Timestamp, f: &Frame) -> io::Result<()> {
        self.frames += 1;
        self.line.clear();
        push_line(&mut self.line, t, &self.iface, f);
        self.out.write_all(self.line.as_bytes())
    }
    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

/// One data or remote frame of a log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Record {
    pub t: Timestamp,
    pub iface: String,
    pub frame: Frame,
}

/// What a line holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Line {
    Frame(Record),
    /// An error frame (CAN_ERR_FLAG in an 8-digit id): no signal data, skipped.
    ErrorFrame,
    Blank,
}

/// A line that is not a candump record; `Display` names the file and the line.
#[derive(Debug, thiserror::Error)]
#[error("{source_name}:{line}: {reason}")]
pub struct ParseError {
    pub source_name: String,
    /// 1-based.
    pub line: usize,
    pub reason: String,
}

const CAN_ERR_FLAG: u32 = 0x2000_0000;

/// Parses one line (without its position: [`LogReader`] adds that to the error).
pub fn parse_line(line: &str) -> Result<Line, String> {
    let mut parts: Vec<&str> = line.split_whitespace().collect();
    if parts.is_empty() {
        return Ok(Line::Blank);
    }
    // Newer can-utils append a direction flag (" R"/" T") to each record.
    if parts.len() == 4 && matches!(parts[3], "R" | "T") {
        parts.truncate(3);
    }
    let [stamp, iface, frame] = parts[..] else {
        return Err(format!(
            "expected '(timestamp) channel id#data', got {} fields",
            parts.len()
        ));
    };
    let t = stamp
        .strip_prefix('(')
        .and_then(|s| s.strip_suffix(')'))
        .ok_or_else(|| format!("timestamp '{stamp}' not in parentheses"))?;
    let t = parse_stamp(t).ok_or_else(|| format!("bad timestamp '{stamp}'"))?;
    let (id_text, rest) = frame
        .split_once('#')
        .ok_or_else(|| format!("no '#' in frame '{frame}'"))?;
    let raw = match id_text.len() {
        3 | 8 => u32::from_str_radix(id_text, 16).map_err(|_| format!("bad id '{id_text}'"))?,
        _ => {
            return Err(format!(
                "id '{id_text}' must have 3 (standard) or 8 (extended) hex digits"
            ))
        }
    };
    let id = if id_text.len() == 8 {
        if raw & CAN_ERR_FLAG != 0 {
            parse_data(rest)?; // a garbled error frame is still a bad line
            return Ok(Line::ErrorFrame);
        }
        Id::Extended(
            ExtendedId::new(raw).ok_or_else(|| format!("extended id '{id_text}' over 29 bits"))?,
        )
    } else {
        Id::Standard(
            StandardId::new(raw as u16)
                .ok_or_else(|| format!("standard id '{id_text}' over 11 bits"))?,
        )
    };
    let frame = if rest.starts_with('#') {
        // dct_core::Frame is classic CAN only; our nodes never send FD.
        return Err("CAN FD frames are not supported".into());
    } else if let Some(dlc) = rest.strip_prefix(['R', 'r']) {
        let dlc = match dlc {
            "" => 0,
            d if d.len() == 1 => d
                .parse::<usize>()
                .ok()
                .filter(|n| *n <= 8)
                .ok_or_else(|| format!("bad remote frame DLC '{d}'"))?,
            d => return Err(format!("bad remote frame DLC '{d}'")),
        };
        <Frame as embedded_can::Frame>::new_remote(id, dlc)
    } else {
        // Some can-utils write '_' + a DLC code (9..15) after 8 data bytes.
        let data = parse_data(rest.split('_').next().unwrap_or(""))?;
        <Frame as embedded_can::Frame>::new(id, &data)
    }
    .ok_or_else(|| "more than 8 data bytes".to_string())?;
    Ok(Line::Frame(Record {
        t,
        iface: iface.to_string(),
        frame,
    }))
}

/// `seconds[.fraction]`, at most nanosecond resolution, exactly (no float on the way).
fn parse_stamp(s: &str) -> Option<Duration> {
    let (int, frac) = s.split_once('.').unwrap_or((s, ""));
    let digits = |d: &str| d.bytes().all(|b| b.is_ascii_digit());
    if int.is_empty() || !digits(int) || !digits(frac) || frac.len() > 9 {
        return None;
    }
    let secs: u64 = int.parse().ok()?;
    let nanos: u32 = if frac.is_empty() {
        0
    } else {
        format!("{frac:0<9}").parse().ok()?
    };
    Some(Duration::new(secs, nanos))
}

fn parse_data(hex: &str) -> Result<Vec<u8>, String> {
    if !hex.len().is_multiple_of(2) {
        return Err(format!("odd number of hex digits in data '{hex}'"));
    }
    (0..hex.len())
        .step_by(2)
        .map(|i| {
            hex.get(i..i + 2)
                .and_then(|b| u8::from_str_radix(b, 16).ok())
                .ok_or_else(|| format!("bad data '{hex}'"))
        })
        .collect()
}

/// Reads the records of a log, line by line; a bad line is an error naming it, and
/// reading goes on after it (a killed candump leaves a truncated last line).
pub struct LogReader<R: BufRead> {
    input: R,
    name: String,
    line: usize,
    buf: Vec<u8>,
    failed: bool,
}

impl<R: BufRead> LogReader<R> {
    /// `name` (usually the path) is what errors call the source.
    pub fn new(input: R, name: &str) -> Self {
        LogReader {
            input,
            name: name.to_string(),
            line: 0,
            buf: Vec::new(),
            failed: false,
        }
    }
}

impl<R: BufRead> Iterator for LogReader<R> {
    /// Blank lines and error frames are skipped.
    type Item = Result<Record, ParseError>;

    fn next(&mut self) -> Option<Self::Item> {
        while !self.failed {
            self.buf.clear();
            self.line += 1;
            let err = |reason: String| ParseError {
                source_name: self.name.clone(),
                line: self.line,
                reason,
            };
            match self.input.read_until(b'\n', &mut self.buf) {
                Ok(0) => return None,
                Ok(_) => {}
                Err(e) => {
                    self.failed = true; // an I/O error would come back on every call
                    return Some(Err(err(e.to_string())));
                }
            }
            // Invalid UTF-8 is replaced, as the Python reader opens logs, so the
            // line is reported as a bad record rather than ending the read.
            match parse_line(&String::from_utf8_lossy(&self.buf)) {
                Ok(Line::Frame(r)) => return Some(Ok(r)),
                Ok(Line::Blank | Line::ErrorFrame) => {}
                Err(reason) => return Some(Err(err(reason))),
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_are_formatted_as_candump_and_format_do() {
        let f = Frame::standard(0x110, &[0x01]).unwrap();
        for us in [
            0,
            1,
            999_999,
            1_000_000,
            12_345_678,
            9_999_999_999_999_999,
            10_000_000_000_000_000,
            u64::MAX,
        ] {
            let t = Duration::from_micros(us);
            let want = format!(
                "({:010}.{:06}) can0 110#01\n",
                t.as_secs(),
                t.subsec_micros()
            );
            assert_eq!(format_line(t, "can0", &f), want, "{us} us");
        }
    }

    #[test]
    fn lines_look_like_candump() {
        let f = Frame::standard(0x110, &[0xde, 0xad, 0x01]).unwrap();
        let line = format_line(Duration::from_micros(12_345_678), "vcan0", &f);
        assert_eq!(line, "(0000000012.345678) vcan0 110#DEAD01\n");
        let e = <Frame as embedded_can::Frame>::new(dct_core::extended_id(0x1234567).unwrap(), &[])
            .unwrap();
        assert_eq!(format_frame(&e), "01234567#");
    }

    #[test]
    fn reader_reads_back_what_the_writer_wrote() {
        let std = Frame::standard(0x110, &[0xde, 0xad, 0x01]).unwrap();
        let empty = Frame::standard(0x7ff, &[]).unwrap();
        let ext = <Frame as embedded_can::Frame>::new(
            dct_core::extended_id(0x1234567).unwrap(),
            &[1, 2, 3, 4, 5, 6, 7, 8],
        )
        .unwrap();
        let remote =
            <Frame as embedded_can::Frame>::new_remote(StandardId::new(0x10).unwrap(), 0).unwrap();
        let written = [
            (Duration::from_micros(0), std),
            (Duration::from_micros(12_345_678), empty),
            (Duration::from_micros(1_700_000_000_000_001), ext),
            (Duration::from_micros(99_999_999), remote),
        ];
        let mut w = LogWriter::new(Vec::new(), "vcan0");
        for (t, f) in &written {
            w.write(*t, f).unwrap();
        }
        let text = w.out;
        let back: Vec<(Timestamp, Frame)> = LogReader::new(&text[..], "mem")
            .map(|r| r.map(|r| (r.t, r.frame)).unwrap())
            .collect();
        assert_eq!(back, written);
    }

    #[test]
    fn bad_lines_are_errors_naming_the_line_and_reading_goes_on() {
        let text = "(1.000000) vcan0 110#00\n\n(1.01) vcan0 11\n(1.02) vcan0 110#001\n\
                    (x) vcan0 110#00\n(1.03) vcan0 800#00\n(1.04) vcan0 20000080#0000\n\
                    (1.05) can1 110#0102 R\n";
        let out: Vec<_> = LogReader::new(text.as_bytes(), "t.log").collect();
        let errs: Vec<String> = out
            .iter()
            .filter_map(|r| r.as_ref().err().map(ToString::to_string))
            .collect();
        assert_eq!(
            errs,
            [
                "t.log:3: no '#' in frame '11'",
                "t.log:4: odd number of hex digits in data '001'",
                "t.log:5: bad timestamp '(x)'",
                "t.log:6: standard id '800' over 11 bits",
            ]
        );
        let ok: Vec<_> = out.into_iter().filter_map(Result::ok).collect();
        assert_eq!(ok.len(), 2, "the error frame is skipped: {ok:?}");
        assert_eq!(ok[1].t, Duration::from_millis(1050));
        assert_eq!(ok[1].iface, "can1");
    }
}
