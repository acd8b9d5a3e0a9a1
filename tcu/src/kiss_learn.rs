//! Kiss-point learning (UDS 0x31 LearnKissPoints), the procedure a workshop tester
//! runs after a clutch change or as the linings wear: for each clutch in turn, with
//! its shaft in neutral and at rest and the engine turning the clutch housing, close
//! the clutch slowly until the input shaft starts to turn. The plates touch there, so
//! the motor angle at that moment is the kiss point.
//!
//! The procedure only says which motor angle each actuator should go to; the TCU
//! carries it out through the same path as a tester's 0x2F adjustment (shaft in
//! neutral first, the clutch moved only once the plant reports the shaft free,
//! handed back open), and ends it when a condition of the start ends. It is a
//! function of the time it is given and of what the plant reported: stepping it
//! twice at one instant changes nothing.
use crate::strategy::{Inputs, NEUTRAL};
use dct_core::Timestamp;
use dct_uds::RoutineState;
use std::time::Duration;

/// The lowest kiss point the TCU accepts [rad]: KissPointAngle's write_range starts
/// there (uds/diagnostics.toml), 2.3 rad short of the force-aided actuator's 8.29 for
/// wear and tolerance. No clutch the TCU drives presses its plates before it.
pub const LOWEST_KISS_RAD: f64 = 6.0;

/// The procedure's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearnParams {
    /// The search starts this far short of the kiss point in use [rad]: 2 rad, and
    /// at most at `lowest_start_rad`. The plates must be apart at the start.
    pub start_below_rad: f64,
    /// The search starts at or below this [rad]: 6, the lowest kiss point 0x2E
    /// accepts (KissPointAngle's write_range). After a clutch change the kiss point in
    /// use may be a worn clutch's (12 rad, say), where a new one (8.3 rad) presses.
    pub lowest_start_rad: f64,
    /// Closing rate of the search [rad/s]: 1.0. The shaft is seen turning two status
    /// cycles (20 ms) after the plates touch, 0.02 rad of travel at this rate; a new
    /// clutch takes about 2 s, one worn by 0.15 mm (3.8 rad later) about 6 s.
    pub rate_rad_s: f64,
    /// The input shaft turns: faster than 20 rpm [rpm], ten steps of the DBC's 2 rpm
    /// DCT_InputSpeed resolution, so no rounding of a shaft at rest reads as motion.
    pub detect_rpm: f64,
    /// The shaft at rest before the search: at most 4 rpm [rpm] (two steps).
    pub rest_rpm: f64,
    /// How far past the start the search goes before it gives up [rad]: 6.5, and at
    /// least to `search_to_rad`; further, the actuator would press a clutch that does
    /// not slip.
    pub search_rad: f64,
    /// The search goes at least to this angle [rad]: 12.5, past the 12.09 rad of the
    /// most worn clutch `plant --clutch-wear` makes (0.15 mm), from any start.
    pub search_to_rad: f64,
    /// The longest wait for the shaft to be in neutral, at rest and the motor at the
    /// start [s]: 8. A free odd shaft coasts down from 800 rpm in about 5 s (its drag
    /// time constant is 1.15 s); a shaft still turning then is turned by something.
    pub approach_timeout: Duration,
    /// The engine runs: at least 500 rpm, the strategy's under-rev guard.
    pub engine_min_rpm: f64,
    /// The motor is at the start: within 0.05 rad (25 steps of ACT_MotorAngle).
    pub at_start_tol_rad: f64,
}

impl Default for LearnParams {
    fn default() -> Self {
        LearnParams {
            start_below_rad: 2.0,
            lowest_start_rad: LOWEST_KISS_RAD,
            rate_rad_s: 1.0,
            detect_rpm: 20.0,
            rest_rpm: 4.0,
            search_rad: 6.5,
            search_to_rad: 12.5,
            approach_timeout: Duration::from_secs(8),
            engine_min_rpm: 500.0,
            at_start_tol_rad: 0.05,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Step {
    /// Shaft to neutral, motor to the start, shaft at rest; since when.
    Approach { since: Timestamp },
    /// Closing from the start; since when.
    Close { since: Timestamp },
}

/// One run of the routine.
#[derive(Debug, Clone, PartialEq)]
pub struct KissLearn {
    params: LearnParams,
    /// The clutch being learned (0 odd, 1 even), while running.
    clutch: usize,
    step: Step,
    start_rad: [f64; 2],
    found: [Option<f64>; 2],
    state: RoutineState,
}

impl KissLearn {
    /// A run starting at `now`, searching around the kiss points in use.
    pub fn start(now: Timestamp, params: LearnParams, kiss_in_use: [f64; 2]) -> Self {
        KissLearn {
            params,
            clutch: 0,
            step: Step::Approach { since: now },
            start_rad: kiss_in_use.map(|k| {
                (k - params.start_below_rad)
                    .min(params.lowest_start_rad)
                    .max(0.0)
            }),
            found: [None; 2],
            state: RoutineState::Running,
        }
    }

    pub fn state(&self) -> RoutineState {
        self.state
    }

    /// What the run found for each clutch so far [rad].
    pub fn found(&self) -> [Option<f64>; 2] {
        self.found
    }

    /// Each clutch's learned kiss point, once the run has completed.
    pub fn learned(&self) -> Option<[f64; 2]> {
        match (self.state, self.found) {
            (RoutineState::Completed, [Some(a), Some(b)]) => Some([a, b]),
            _ => None,
        }
    }

    /// The engine turns the clutch housings: the procedure needs it.
    pub fn engine_running(&self, i: &Inputs) -> bool {
        i.engine_rpm >= self.params.engine_min_rpm
    }

    /// Ends a running run with `state` (Stopped, Aborted).
    pub fn end(&mut self, state: RoutineState) {
        if self.state == RoutineState::Running {
            self.state = state;
        }
    }

    /// The motor angle each actuator should go to at `now` (`None`: not this run's),
    /// after taking in what the plant reported.
    pub fn step(&mut self, now: Timestamp, i: &Inputs) -> [Option<f64>; 2] {
        let mut cmd = [None; 2];
        if self.state != RoutineState::Running {
            return cmd;
        }
        let k = self.clutch;
        let p = self.params;
        let start = self.start_rad[k];
        match self.step {
            Step::Approach { since } => {
                let ready = i.engaged[k] == NEUTRAL
                    && (i.motor_angle_rad[k] - start).abs() <= p.at_start_tol_rad
                    && i.input_rpm[k] <= p.rest_rpm;
                if ready {
                    self.step = Step::Close { since: now };
                } else if now.saturating_sub(since) > p.approach_timeout {
                    self.state = RoutineState::Failed;
                    return cmd;
                }
                cmd[k] = Some(start);
            }
            Step::Close { since } => {
                if i.input_rpm[k] > p.detect_rpm {
                    self.found[k] = Some(i.motor_angle_rad[k]);
                    if k == 0 {
                        // The odd clutch is handed back (open) while the even one
                        // starts its approach.
                        self.clutch = 1;
                        self.step = Step::Approach { since: now };
                        return self.step(now, i);
                    }
                    self.state = RoutineState::Completed;
                    return cmd;
                }
                let travel = p.rate_rad_s * now.saturating_sub(since).as_secs_f64();
                if travel > p.search_rad.max(p.search_to_rad - start) {
                    self.state = RoutineState::Failed;
                    return cmd;
                }
                cmd[k] = Some(start + travel);
            }
        }
        cmd
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(n: u64) -> Timestamp {
        Timestamp::from_millis(n)
    }

    /// The kiss points in use when a run starts [rad] (made up: any above 8 rad
    /// starts the search at 6).
    const IN_USE: [f64; 2] = [8.4; 2];

    /// A clutch whose shaft turns once the motor is past `kiss` [rad], the motor
    /// at its command at once.
    fn bench(kiss: [f64; 2]) -> (KissLearn, Vec<[Option<f64>; 2]>) {
        let mut run = KissLearn::start(ms(0), LearnParams::default(), IN_USE);
        let mut i = Inputs {
            engine_rpm: 800.0,
            ..Inputs::default()
        };
        let mut cmds = vec![];
        for t in 0..3000 {
            let c = run.step(ms(10 * t), &i);
            // Stepping again at one instant changes nothing.
            assert_eq!(run.clone().step(ms(10 * t), &i), c);
            cmds.push(c);
            for k in 0..2 {
                i.motor_angle_rad[k] = c[k].unwrap_or(0.0);
                i.input_rpm[k] = if i.motor_angle_rad[k] > kiss[k] {
                    100.0
                } else {
                    0.0
                };
            }
            if run.state() != RoutineState::Running {
                break;
            }
        }
        (run, cmds)
    }

    #[test]
    fn learns_each_clutch_in_turn_within_one_step_of_travel() {
        let (run, cmds) = bench([8.6, 9.1]);
        assert_eq!(run.state(), RoutineState::Completed);
        let [a, b] = run.learned().expect("both learned");
        // One 10 ms step at 1 rad/s is 0.01 rad.
        assert!(
            (a - 8.6).abs() <= 0.011 && (b - 9.1).abs() <= 0.011,
            "{a} {b}"
        );
        // Never both clutches at once, and each search starts 2 rad short.
        assert!(cmds.iter().all(|c| c[0].is_none() || c[1].is_none()));
        assert_eq!(cmds[0], [Some(6.0), None]);
        // Below 6 rad only for a kiss point in use under 8 rad.
        let low = KissLearn::start(ms(0), LearnParams::default(), [7.5, 12.1]);
        assert_eq!(low.start_rad, [5.5, 6.0]);
    }

    #[test]
    fn a_kiss_point_beyond_the_search_fails_and_a_stop_ends_it() {
        let (run, _) = bench([12.6, 9.0]);
        assert_eq!(run.state(), RoutineState::Failed);
        assert_eq!(run.learned(), None);
        let mut run = KissLearn::start(ms(0), LearnParams::default(), IN_USE);
        run.end(RoutineState::Stopped);
        assert_eq!(run.step(ms(10), &Inputs::default()), [None; 2]);
        // An ended run keeps how it ended.
        run.end(RoutineState::Aborted);
        assert_eq!(run.state(), RoutineState::Stopped);
    }

    #[test]
    fn a_shaft_that_does_not_come_to_rest_fails_after_the_approach_timeout() {
        let mut run = KissLearn::start(ms(0), LearnParams::default(), IN_USE);
        let i = Inputs {
            engine_rpm: 800.0,
            input_rpm: [300.0, 0.0],
            motor_angle_rad: [6.0, 0.0],
            ..Inputs::default()
        };
        let c = run.step(ms(8000), &i);
        assert_eq!(c, [Some(6.0), None]);
        assert_eq!(run.step(ms(8010), &i), [None; 2]);
        assert_eq!(run.state(), RoutineState::Failed);
    }
}
