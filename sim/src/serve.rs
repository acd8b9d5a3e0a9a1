//! `dct-sim serve`: the TCU and the plant in lockstep virtual time, with the rest of
//! the bus (the driver, diagnostic testers) in another process that speaks a line
//! protocol on standard input and output.
//!
//! Why: a tester built on third-party stacks (udsoncan over can-isotp) can then run a
//! whole diagnostic session against the real cores in virtual time, reproducibly and
//! much faster than real time, with no bus and no VM. `tools/dct_tools/simlink.py` is
//! the Python side.
//!
//! The protocol, one line each way per item:
//! - `(T) IFACE ID#DATA` (a candump `-l` line): a frame the other side sends at the
//!   current virtual instant (`T` and `IFACE` are ignored). No answer.
//! - `run MS`: advance virtual time by MS milliseconds (1..=60000). The answer is every
//!   frame the TCU and the plant sent in that time (candump lines with virtual stamps),
//!   then `at SECONDS`.
//! - `plant off` / `plant on`: the plant process killed (its state lost, as with
//!   SIGKILL) or started afresh. Answer: `at SECONDS`.
//! - `quit`, or the end of the input: stop.
//!
//! A line that is none of these is answered `error: REASON` and changes nothing, so
//! the other side can report it.
use dct_core::{Frame, Node, Timestamp};
use dct_io::candump::{format_line, parse_line, Line};
use dct_io::run::Lockstep;
use std::collections::VecDeque;
use std::io::{self, BufRead, Write};
use std::time::Duration;

/// The longest `run` [ms]: a minute of virtual time per command, so that a typo does
/// not run for hours before the other side hears anything.
pub const MAX_RUN_MS: u64 = 60_000;

/// The other process as a node: sends what it was given, at the instant given.
#[derive(Default)]
struct External {
    tx: VecDeque<Frame>,
    at: Timestamp,
}

impl Node for External {
    fn handle_frame(&mut self, _now: Timestamp, _frame: &Frame) {}
    fn handle_timeout(&mut self, _now: Timestamp) {}
    fn poll_transmit(&mut self) -> Option<Frame> {
        self.tx.pop_front()
    }
    fn poll_timeout(&self) -> Option<Timestamp> {
        (!self.tx.is_empty()).then_some(self.at)
    }
}

/// A node that can be killed and started afresh, as a process can. A fresh node
/// sees time from zero (as a process's clock starts with it), so its cycles and
/// integrators start as at power-on.
pub struct Restartable<N, F: Fn() -> N> {
    make: F,
    live: Option<(Timestamp, N)>,
}

impl<N: Node, F: Fn() -> N> Restartable<N, F> {
    /// Running from `now`.
    pub fn started(make: F, now: Timestamp) -> Self {
        let live = Some((now, make()));
        Restartable { make, live }
    }
    pub fn stop(&mut self) {
        self.live = None;
    }
    /// Starts a fresh node at `now`; a running one is left as it is.
    pub fn start(&mut self, now: Timestamp) {
        if self.live.is_none() {
            self.live = Some((now, (self.make)()));
        }
    }
    /// The running node, if any.
    pub fn node(&self) -> Option<&N> {
        self.live.as_ref().map(|(_, n)| n)
    }
}

impl<N: Node, F: Fn() -> N> Node for Restartable<N, F> {
    fn handle_frame(&mut self, now: Timestamp, frame: &Frame) {
        if let Some((t0, n)) = &mut self.live {
            n.handle_frame(now.saturating_sub(*t0), frame);
        }
    }
    fn handle_timeout(&mut self, now: Timestamp) {
        if let Some((t0, n)) = &mut self.live {
            n.handle_timeout(now.saturating_sub(*t0));
        }
    }
    fn poll_transmit(&mut self) -> Option<Frame> {
        self.live.as_mut().and_then(|(_, n)| n.poll_transmit())
    }
    fn poll_timeout(&self) -> Option<Timestamp> {
        self.live
            .as_ref()
            .and_then(|(t0, n)| n.poll_timeout().map(|t| t + *t0))
    }
}

/// What a session did, for the summary line.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Served {
    /// Frames the other side sent.
    pub frames_in: u64,
    /// Frames the TCU and the plant sent.
    pub frames_out: u64,
    /// Lines answered with `error:`.
    pub errors: u64,
    pub end: Timestamp,
}

/// Runs the protocol until `quit` or the end of `input`; candump lines name `iface`.
/// Every frame on the bus (the other side's included) also goes to `log` with its
/// virtual stamp.
pub fn serve<N: Node, F: Fn() -> N>(
    input: impl BufRead,
    mut out: impl Write,
    iface: &str,
    tcu: &mut dyn Node,
    plant: &mut Restartable<N, F>,
    mut log: impl FnMut(Timestamp, &Frame) -> io::Result<()>,
) -> io::Result<Served> {
    let mut ls = Lockstep::new(3);
    let mut ext = External::default();
    let mut served = Served::default();
    for line in input.lines() {
        let line = line?;
        let now = ls.now();
        let words: Vec<&str> = line.split_whitespace().collect();
        let reply = match words.as_slice() {
            [] => continue,
            ["quit"] => break,
            ["run", ms] => match ms.parse::<u64>() {
                Ok(ms) if (1..=MAX_RUN_MS).contains(&ms) => {
                    let until = now + Duration::from_millis(ms);
                    let mut sent = String::new();
                    let mut log_err = None;
                    let mut frames_out = 0;
                    ls.run_until_by_sender(&mut [&mut ext, &mut *tcu, &mut *plant], until, |i, t, f| {
                        if log_err.is_none() {
                            log_err = log(t, f).err();
                        }
                        // The other side knows its own frames.
                        if i != 0 {
                            sent.push_str(&format_line(t, iface, f));
                            frames_out += 1;
                        }
                    })
                    .map_err(|e| io::Error::other(e.to_string()))?;
                    if let Some(e) = log_err {
                        return Err(e);
                    }
                    served.frames_out += frames_out;
                    sent + &at(ls.now())
                }
                _ => format!("error: run takes 1..={MAX_RUN_MS} ms, got '{ms}'\n"),
            },
            ["plant", "off"] => {
                plant.stop();
                at(now)
            }
            ["plant", "on"] => {
                plant.start(now);
                at(now)
            }
            _ => match parse_line(&line) {
                Ok(Line::Frame(rec)) => {
                    ext.tx.push_back(rec.frame);
                    ext.at = now;
                    served.frames_in += 1;
                    continue;
                }
                Ok(Line::ErrorFrame) => "error: an error frame cannot be sent\n".to_string(),
                Ok(Line::Blank) => continue,
                Err(e) => format!(
                    "error: '{}' is neither a command (run MS, plant on|off, quit) nor a candump line: {e}\n",
                    line.trim()
                ),
            },
        };
        if reply.starts_with("error:") {
            served.errors += 1;
        }
        out.write_all(reply.as_bytes())?;
        out.flush()?;
    }
    served.end = ls.now();
    Ok(served)
}

fn at(t: Timestamp) -> String {
    format!("at {}.{:06}\n", t.as_secs(), t.subsec_micros())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sends one frame with its id every 10 ms from its start, and a frame with the
    /// first byte + 1 when it hears one on 0x100 (a request answered).
    struct Echo {
        next: Timestamp,
        tx: VecDeque<Frame>,
    }
    impl Node for Echo {
        fn handle_frame(&mut self, _now: Timestamp, f: &Frame) {
            if f.standard_id() == Some(0x100) {
                let d = embedded_can::Frame::data(f);
                let reply = Frame::standard(0x101, &[d[0] + 1]).expect("1 byte");
                self.tx.push_back(reply);
            }
        }
        fn handle_timeout(&mut self, now: Timestamp) {
            while self.next <= now {
                self.next += Duration::from_millis(10);
            }
            self.tx
                .push_back(Frame::standard(0x200, &[0]).expect("1 byte"));
        }
        fn poll_transmit(&mut self) -> Option<Frame> {
            self.tx.pop_front()
        }
        fn poll_timeout(&self) -> Option<Timestamp> {
            Some(self.next)
        }
    }
    fn echo() -> Echo {
        Echo {
            next: Duration::ZERO,
            tx: VecDeque::new(),
        }
    }

    fn run(input: &str) -> (String, Served, Vec<String>) {
        let mut tcu = Restartable::started(echo, Duration::ZERO);
        let mut plant = Restartable::started(|| Silent, Duration::ZERO);
        let mut out = Vec::new();
        let mut logged = Vec::new();
        let served = serve(
            input.as_bytes(),
            &mut out,
            "sim",
            &mut tcu,
            &mut plant,
            |t, f| {
                logged.push(format_line(t, "log", f));
                Ok(())
            },
        )
        .expect("in memory");
        (String::from_utf8(out).expect("utf-8"), served, logged)
    }

    struct Silent;
    impl Node for Silent {
        fn handle_frame(&mut self, _: Timestamp, _: &Frame) {}
        fn handle_timeout(&mut self, _: Timestamp) {}
        fn poll_transmit(&mut self) -> Option<Frame> {
            None
        }
        fn poll_timeout(&self) -> Option<Timestamp> {
            None
        }
    }

    #[test]
    fn a_frame_sent_between_runs_is_answered_at_that_instant_and_logged() {
        let (out, served, logged) = run("run 20\n(0.0) x 100#05\nrun 5\n");
        assert_eq!(
            out,
            "(0000000000.000000) sim 200#00\n(0000000000.010000) sim 200#00\n(0000000000.020000) sim 200#00\nat 0.020000\n\
             (0000000000.020000) sim 101#06\nat 0.025000\n"
        );
        assert_eq!(served.frames_in, 1);
        assert_eq!(served.frames_out, 4);
        // The other side's frame is in the log, at the instant it was sent.
        assert!(logged.contains(&"(0000000000.020000) log 100#05\n".to_string()));
        assert_eq!(served.end, Duration::from_millis(25));
    }

    #[test]
    fn a_restarted_node_starts_from_its_own_zero_and_a_stopped_one_is_silent() {
        let mut tcu = Restartable::started(|| Silent, Duration::ZERO);
        let mut plant = Restartable::started(echo, Duration::ZERO);
        let mut out = Vec::new();
        let input = "run 10\nplant off\nrun 30\nplant on\nrun 10\n";
        serve(
            input.as_bytes(),
            &mut out,
            "sim",
            &mut tcu,
            &mut plant,
            |_, _| Ok(()),
        )
        .expect("in memory");
        let text = String::from_utf8(out).expect("utf-8");
        let stamps: Vec<&str> = text
            .lines()
            .filter(|l| l.contains("200#"))
            .map(|l| &l[..19])
            .collect();
        // 0 and 10 ms; silent to 40 ms; fresh at 40 ms (its zero) and 50 ms.
        assert_eq!(
            stamps,
            [
                "(0000000000.000000)",
                "(0000000000.010000)",
                "(0000000000.040000)",
                "(0000000000.050000)"
            ]
        );
        assert!(
            text.contains("at 0.010000\nat 0.010000\nat 0.040000\nat 0.040000\n"),
            "{text}"
        );
    }

    #[test]
    fn bad_lines_are_answered_with_an_error_and_change_nothing() {
        let (out, served, _) =
            run("run 0\nrun x\nrun 60001\nhello\n(0.0) x 1234#00\nrun 1\nquit\nrun 10\n");
        let lines: Vec<&str> = out.lines().collect();
        assert_eq!(served.errors, 5, "{out}");
        assert!(lines[..5].iter().all(|l| l.starts_with("error: ")), "{out}");
        assert!(lines[3].contains("'hello' is neither a command"), "{out}");
        // The run after the errors starts at 0, and nothing runs after quit.
        assert_eq!(
            lines[5..],
            ["(0000000000.000000) sim 200#00", "at 0.001000"]
        );
        assert_eq!(served.end, Duration::from_millis(1));
    }
}
