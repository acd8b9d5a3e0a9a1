//! Actuator self-test (UDS 0x31 ActuatorSelfTest): a travel and current check of
//! each clutch actuator in turn, as an end-of-line or workshop tester runs it. With
//! its shaft in neutral, the actuator is sent from open to a test angle past the kiss
//! point and back; it passes when it gets there and back in time and its motor
//! current stays within the supply's limit.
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
    /// Where the actuator is sent [rad]: 12, 3.7 rad past a new clutch's kiss point
    /// (vehicle/dct250.toml), where the plates press with about 1400 N: the assist
    /// spring and the diaphragm both load the motor on the way.
    pub test_angle_rad: f64,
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
            test_angle_rad: 12.0,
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
    /// The shaft never reported neutral or the actuator never reported open.
    NotReady,
}

impl Verdict {
    pub fn code(self) -> u8 {
        match self {
            Verdict::Passed => 0,
            Verdict::TravelTooSlow => 1,
            Verdict::ReturnTooSlow => 2,
            Verdict::Overcurrent => 3,
            Verdict::NotReady => 4,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Step {
    /// Shaft to neutral, actuator open; since when.
    Prepare { since: Timestamp },
    /// Out to the test angle; since when.
    Out { since: Timestamp },
    /// Back to open; since when, and how long the way out took.
    Back {
        since: Timestamp,
        travel: Duration,
        reached: bool,
    },
}

/// One run of the routine.
#[derive(Debug, Clone, PartialEq)]
pub struct SelfTest {
    params: SelfTestParams,
    actuator: usize,
    step: Step,
    peak_a: f64,
    results: [Option<ActuatorResult>; 2],
    state: RoutineState,
}

impl SelfTest {
    pub fn start(now: Timestamp, params: SelfTestParams) -> Self {
        SelfTest {
            params,
            actuator: 0,
            step: Step::Prepare { since: now },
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
        match self.step {
            Step::Prepare { since } => {
                // Each change of step is followed by the new step at the same instant,
                // so stepping again at `now` changes nothing.
                if i.engaged[k] == NEUTRAL && angle.abs() <= p.open_tol_rad {
                    self.step = Step::Out { since: now };
                    self.peak_a = 0.0;
                    return self.step(now, i);
                }
                if now.saturating_sub(since) > p.prepare_timeout {
                    return self.judge(
                        now,
                        i,
                        Verdict::NotReady,
                        p.prepare_timeout,
                        Duration::ZERO,
                    );
                }
                cmd[k] = Some(0.0);
            }
            Step::Out { since } => {
                self.peak_a = self.peak_a.max(i.motor_current_a[k].abs());
                let took = now.saturating_sub(since);
                let reached = (angle - p.test_angle_rad).abs() <= p.arrive_tol_rad;
                if reached || took > p.give_up {
                    self.step = Step::Back {
                        since: now,
                        travel: took,
                        reached,
                    };
                    return self.step(now, i);
                }
                cmd[k] = Some(p.test_angle_rad);
            }
            Step::Back {
                since,
                travel,
                reached,
            } => {
                self.peak_a = self.peak_a.max(i.motor_current_a[k].abs());
                let took = now.saturating_sub(since);
                let open = angle.abs() <= p.open_tol_rad;
                if open || took > p.give_up {
                    let verdict = if !reached || travel > p.travel_limit {
                        Verdict::TravelTooSlow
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
        let mut run = SelfTest::start(ms(0), SelfTestParams::default());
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
    }
}
