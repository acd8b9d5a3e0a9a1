//! Actuator self-test (UDS 0x31 ActuatorSelfTest): a travel and current check of
//! each clutch actuator in turn, as an end-of-line or workshop tester runs it. With
//! its shaft in neutral, the actuator is sent from open to a test angle past the kiss
//! point and back; it passes when it gets there and back in time, the plates press
//! there, and its motor current stays within the supply's limit.
//!
//! Like the kiss-point learning, it only says which motor angle each actuator should
//! go to (through the TCU's 0x2F path: shaft in neutral first, handed back open), and
//! judges from what the plant reports in ACTn_Status. A function of the time it is
//! given and of those reports.
use crate::strategy::{Inputs, NEUTRAL};
use dct_core::Timestamp;
use dct_uds::RoutineState;
use std::time::Duration;

/// The check's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SelfTestParams {
    /// Where the actuator is sent: this far past the kiss point in use [rad], 3.7,
    /// where a new clutch's plates press with about 1400 N (12 rad for the profile's
    /// kiss point): the assist spring and the diaphragm both load the motor on the way.
    pub past_kiss_rad: f64,
    /// The plates press there: at least 500 N [N] (a third of the new clutch's 1400 N;
    /// a motor turning free of its screw or lever, or no clutch, gives none).
    pub min_force_n: f64,
    /// Arrived: within 0.1 rad of the test angle (50 steps of ACT_MotorAngle).
    pub arrive_tol_rad: f64,
    /// The longest a healthy actuator may take to the test angle [s]: 0.30, about
    /// twice the 0.15 s the paper's actuator takes (sim/tests/self_test.rs measures it).
    pub travel_limit: Duration,
    /// Back open: under 0.5 rad.
    pub open_tol_rad: f64,
    /// The longest the way back may take [s]: 0.30, as out.
    pub return_limit: Duration,
    /// The most current the motor may draw [A]: 8.5, the drive's 8 A limit with room
    /// for its current loop (the paper models reach -8.02..7.96 A, ACT1_MotorCurrent's
    /// DBC comment); more means the limit failed.
    pub max_current_a: f64,
    /// The longest wait for the shaft to be in neutral and the actuator open [s]: 2.
    pub prepare_timeout: Duration,
    /// How long a failing step is given before the actuator is judged [s]: 1.
    pub give_up: Duration,
}

impl Default for SelfTestParams {
    fn default() -> Self {
        SelfTestParams {
            past_kiss_rad: 3.7,
            min_force_n: 500.0,
            arrive_tol_rad: 0.1,
            travel_limit: Duration::from_millis(300),
            open_tol_rad: 0.5,
            return_limit: Duration::from_millis(300),
            max_current_a: 8.5,
            prepare_timeout: Duration::from_secs(2),
            give_up: Duration::from_secs(1),
        }
    }
}

/// One actuator's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorResult {
    pub verdict: Verdict,
    /// Time from the command to the test angle [s] (the give-up time when it never
    /// got there).
    pub travel: Duration,
    /// Time back to open [s].
    pub back: Duration,
    /// The largest |motor current| reported meanwhile [A].
    pub peak_current_a: f64,
}

/// What a check found; its code is the DID ActuatorNSelfTest's value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    Passed,
    /// Did not reach the test angle within the travel limit (or at all).
    TravelTooSlow,
    /// Did not come back open within the return limit.
    ReturnTooSlow,
    /// Drew more than the current limit.
    Overcurrent,
    /// Never reported open before its check.
    NotOpen,
    /// Reached the test angle with the plates not pressing.
    NoForce,
}

impl Verdict {
    pub fn code(self) -> u8 {
        match self {
            Verdict::Passed => 0,
            Verdict::TravelTooSlow => 1,
            Verdict::ReturnTooSlow => 2,
            Verdict::Overcurrent => 3,
            Verdict::NotOpen => 4,
            Verdict::NoForce => 5,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Step {
    /// Shaft to neutral, actuator open; since when.
    Prepare { since: Timestamp },
    /// Out to the test angle; since when.
    Out { since: Timestamp },
    /// Back to open; since when, how long the way out took, and the force there
    /// (`None`: never got there).
    Back {
        since: Timestamp,
        travel: Duration,
        force_n: Option<f64>,
    },
}

/// One run of the routine.
#[derive(Debug, Clone, PartialEq)]
pub struct SelfTest {
    params: SelfTestParams,
    actuator: usize,
    step: Step,
    /// Each actuator's test angle [rad].
    test_rad: [f64; 2],
    peak_a: f64,
    results: [Option<ActuatorResult>; 2],
    state: RoutineState,
}

impl SelfTest {
    /// A run starting at `now`; `kiss_in_use` the kiss points the fills aim at.
    pub fn start(now: Timestamp, params: SelfTestParams, kiss_in_use: [f64; 2]) -> Self {
        SelfTest {
            params,
            actuator: 0,
            step: Step::Prepare { since: now },
            test_rad: kiss_in_use.map(|k| k + params.past_kiss_rad),
            peak_a: 0.0,
            results: [None; 2],
            state: RoutineState::Running,
        }
    }

    pub fn state(&self) -> RoutineState {
        self.state
    }

    /// Each actuator's result, once it has one.
    pub fn results(&self) -> [Option<ActuatorResult>; 2] {
        self.results
    }

    /// Both actuators passed (`None` until the run has completed).
    pub fn passed(&self) -> Option<bool> {
        match (self.state, self.results) {
            (RoutineState::Completed, [Some(a), Some(b)]) => {
                Some(a.verdict == Verdict::Passed && b.verdict == Verdict::Passed)
            }
            _ => None,
        }
    }

    /// Ends a running run with `state` (Stopped, Aborted).
    pub fn end(&mut self, state: RoutineState) {
        if self.state == RoutineState::Running {
            self.state = state;
        }
    }

    /// The motor angle each actuator should go to at `now` (`None`: not this run's;
    /// `Some(0.0)` is open), after taking in what the plant reported.
    pub fn step(&mut self, now: Timestamp, i: &Inputs) -> [Option<f64>; 2] {
        let mut cmd = [None; 2];
        if self.state != RoutineState::Running {
            return cmd;
        }
        let k = self.actuator;
        let p = self.params;
        let angle = i.motor_angle_rad[k];
        let test = self.test_rad[k];
        match self.step {
            Step::Prepare { since } => {
                // Each change of step is followed by the new step at the same instant,
                // so stepping again at `now` changes nothing.
                let neutral = i.engaged[k] == NEUTRAL;
                if neutral && angle.abs() <= p.open_tol_rad {
                    self.step = Step::Out { since: now };
                    return self.step(now, i);
                }
                if now.saturating_sub(since) > p.prepare_timeout {
                    if !neutral {
                        // A condition of the check, not a fault of the actuator.
                        self.state = RoutineState::Aborted;
                        return cmd;
                    }
                    let timeout = p.prepare_timeout;
                    return self.judge(now, i, Verdict::NotOpen, timeout, Duration::ZERO);
                }
                cmd[k] = Some(0.0);
            }
            Step::Out { since } => {
                self.peak_a = self.peak_a.max(i.motor_current_a[k].abs());
                let took = now.saturating_sub(since);
                let reached = (angle - test).abs() <= p.arrive_tol_rad;
                if reached || took > p.give_up {
                    self.step = Step::Back {
                        since: now,
                        travel: took,
                        force_n: reached.then_some(i.normal_force_n[k]),
                    };
                    return self.step(now, i);
                }
                cmd[k] = Some(test);
            }
            Step::Back {
                since,
                travel,
                force_n,
            } => {
                self.peak_a = self.peak_a.max(i.motor_current_a[k].abs());
                let took = now.saturating_sub(since);
                let open = angle.abs() <= p.open_tol_rad;
                if open || took > p.give_up {
                    let verdict = if force_n.is_none() || travel > p.travel_limit {
                        Verdict::TravelTooSlow
                    } else if force_n.is_some_and(|f| f < p.min_force_n) {
                        Verdict::NoForce
                    } else if !open || took > p.return_limit {
                        Verdict::ReturnTooSlow
                    } else if self.peak_a > p.max_current_a {
                        Verdict::Overcurrent
                    } else {
                        Verdict::Passed
                    };
                    return self.judge(now, i, verdict, travel, took);
                }
                cmd[k] = Some(0.0);
            }
        }
        cmd
    }

    /// Records the actuator's result and goes on to the next, or completes.
    fn judge(
        &mut self,
        now: Timestamp,
        i: &Inputs,
        verdict: Verdict,
        travel: Duration,
        back: Duration,
    ) -> [Option<f64>; 2] {
        self.results[self.actuator] = Some(ActuatorResult {
            verdict,
            travel,
            back,
            peak_current_a: self.peak_a,
        });
        self.peak_a = 0.0;
        if self.actuator == 0 {
            self.actuator = 1;
            self.step = Step::Prepare { since: now };
            return self.step(now, i);
        }
        self.state = RoutineState::Completed;
        [None; 2]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(n: u64) -> Timestamp {
        Timestamp::from_millis(n)
    }

    /// Actuators that move at `rate` [rad/s] towards their command (0 for a seized
    /// one), drawing `amps` while they move.
    fn bench(rate: [f64; 2], amps: f64) -> SelfTest {
        bench_with(rate, amps, 800.0)
    }

    /// As [`bench`], the plates pressing with `force` [N] past 10 rad.
    fn bench_with(rate: [f64; 2], amps: f64, force: f64) -> SelfTest {
        // The test angle: 8.3 + 3.7 = 12 rad.
        let mut run = SelfTest::start(ms(0), SelfTestParams::default(), [8.3; 2]);
        let mut i = Inputs::default();
        for t in 0..1000 {
            let c = run.step(ms(10 * t), &i);
            assert_eq!(run.clone().step(ms(10 * t), &i), c);
            for k in 0..2 {
                let target = c[k].unwrap_or(0.0);
                let d = target - i.motor_angle_rad[k];
                let stepped = d.clamp(-rate[k] * 0.01, rate[k] * 0.01);
                i.motor_angle_rad[k] += stepped;
                i.motor_current_a[k] = if stepped != 0.0 { amps } else { 0.0 };
                i.normal_force_n[k] = if i.motor_angle_rad[k] > 10.0 {
                    force
                } else {
                    0.0
                };
            }
            if run.state() != RoutineState::Running {
                break;
            }
        }
        run
    }

    #[test]
    fn healthy_actuators_pass_with_their_travel_times() {
        let run = bench([100.0, 100.0], 8.0);
        assert_eq!(run.passed(), Some(true));
        let r = run.results()[1].expect("result");
        // 12 rad at 100 rad/s: 0.12 s, seen at the 10 ms step after.
        assert_eq!((r.travel, r.back), (ms(120), ms(120)));
        assert_eq!(r.peak_current_a, 8.0);
    }

    #[test]
    fn a_seized_or_slow_actuator_or_too_much_current_fails_its_check() {
        let run = bench([100.0, 0.0], 8.0);
        assert_eq!(run.passed(), Some(false));
        let [a, b] = run.results();
        assert_eq!(a.map(|a| a.verdict), Some(Verdict::Passed));
        assert_eq!(b.map(|b| b.verdict), Some(Verdict::TravelTooSlow));
        let slow = bench([30.0, 100.0], 8.0).results()[0].expect("result");
        assert_eq!(slow.verdict, Verdict::TravelTooSlow);
        let hot = bench([100.0, 100.0], 9.0).results()[0].expect("result");
        assert_eq!(hot.verdict, Verdict::Overcurrent);
        // A motor turning free of its clutch: there, but nothing pressed.
        let free = bench_with([100.0, 100.0], 8.0, 0.0).results()[0].expect("result");
        assert_eq!(free.verdict, Verdict::NoForce);
    }

    #[test]
    fn a_shaft_that_stays_in_gear_aborts_without_a_verdict() {
        let mut run = SelfTest::start(ms(0), SelfTestParams::default(), [8.3; 2]);
        let i = Inputs {
            engaged: [1, 0],
            ..Inputs::default()
        };
        assert_eq!(run.step(ms(2000), &i), [Some(0.0), None]);
        assert_eq!(run.step(ms(2010), &i), [None; 2]);
        assert_eq!(run.state(), RoutineState::Aborted);
        assert_eq!((run.passed(), run.results()), (None, [None; 2]));
        // An actuator that never reports open fails its check (verdict 4), and the
        // next one's peak current is its own.
        let mut run = SelfTest::start(ms(0), SelfTestParams::default(), [8.3; 2]);
        let stuck = Inputs {
            motor_angle_rad: [3.0, 0.0],
            motor_current_a: [8.0, 0.0],
            ..Inputs::default()
        };
        run.step(ms(2010), &stuck);
        let r = run.results()[0].expect("judged");
        assert_eq!(r.verdict, Verdict::NotOpen);
        assert_eq!(run.peak_a, 0.0);
    }
}
