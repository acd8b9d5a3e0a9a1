//! The routines a tester runs with 0x31 RoutineControl (the description's
//! `[[routine]]`s), at most one at a time: kiss-point learning and the actuator
//! self-test. Each keeps its last run since power-on (for requestRoutineResults);
//! what one learned and the self-test's verdict outlive the run.
use crate::kiss_learn::{KissLearn, LearnParams};
use crate::self_test::{SelfTest, SelfTestParams};
use crate::strategy::Inputs;
use dct_core::Timestamp;
use dct_uds::RoutineState;

/// The description's names of the routines.
pub const LEARN_KISS: &str = "LearnKissPoints";
pub const SELF_TEST: &str = "ActuatorSelfTest";

#[derive(Debug, Clone, Default)]
pub(crate) struct Routines {
    pub learn: Option<KissLearn>,
    pub self_test: Option<SelfTest>,
    /// Each clutch's kiss point [rad] as last learned, persisted with the identity.
    pub learned_kiss_rad: [Option<f64>; 2],
    /// A self-test that completed and whose verdict (passed) the fault memory has
    /// not taken yet.
    pub verdict: Option<bool>,
}

impl Routines {
    /// After an ECU reset: no routine runs, what was learned stays (a verdict not
    /// yet taken belongs to the cycle the reset ended, and is dropped).
    pub fn restarted(&self) -> Routines {
        Routines {
            learned_kiss_rad: self.learned_kiss_rad,
            ..Routines::default()
        }
    }

    pub fn state(&self, routine: &str) -> RoutineState {
        let state = match routine {
            LEARN_KISS => self.learn.as_ref().map(KissLearn::state),
            SELF_TEST => self.self_test.as_ref().map(SelfTest::state),
            _ => None,
        };
        state.unwrap_or(RoutineState::NotRun)
    }

    /// A routine runs now.
    pub fn running(&self) -> bool {
        [LEARN_KISS, SELF_TEST]
            .iter()
            .any(|r| self.state(r) == RoutineState::Running)
    }

    /// startRoutine of `routine` at `now`; `standing` the conditions it shares with
    /// 0x2F (the caller checks them), `kiss` the kiss points in use.
    pub fn start(
        &mut self,
        now: Timestamp,
        routine: &str,
        i: &Inputs,
        standing: bool,
        kiss: [f64; 2],
    ) -> Result<(), u8> {
        let refused = Err(dct_uds::nrc::CONDITIONS_NOT_CORRECT);
        if !standing || self.running() {
            return refused;
        }
        match routine {
            LEARN_KISS => {
                let learn = KissLearn::start(now, LearnParams::default(), kiss);
                if !learn.engine_running(i) {
                    return refused;
                }
                self.learn = Some(learn);
            }
            SELF_TEST => {
                self.self_test = Some(SelfTest::start(now, SelfTestParams::default(), kiss));
            }
            _ => return Err(dct_uds::nrc::REQUEST_OUT_OF_RANGE),
        }
        Ok(())
    }

    pub fn stop(&mut self, routine: &str) -> Result<(), u8> {
        match routine {
            LEARN_KISS => self.learn.as_mut().map(|r| r.end(RoutineState::Stopped)),
            SELF_TEST => self
                .self_test
                .as_mut()
                .map(|r| r.end(RoutineState::Stopped)),
            _ => None,
        }
        .ok_or(dct_uds::nrc::REQUEST_SEQUENCE_ERROR)
    }

    /// The motor angles the running routine asks for at `now`, after ending it when
    /// `holds(routine)` says its conditions (those it shares with 0x2F, its session and
    /// security level) no longer hold; `None` when none runs. Takes
    /// in what a run that ends now found. `learned` is set when new kiss points were.
    pub fn step(
        &mut self,
        now: Timestamp,
        i: &Inputs,
        holds: impl Fn(&str) -> bool,
    ) -> Option<([Option<f64>; 2], bool)> {
        if let Some(learn) = self
            .learn
            .as_mut()
            .filter(|r| r.state() == RoutineState::Running)
        {
            if !(holds(LEARN_KISS) && learn.engine_running(i)) {
                learn.end(RoutineState::Aborted);
            }
            let cmd = learn.step(now, i);
            let learned = learn.learned();
            if let Some(k) = learned {
                self.learned_kiss_rad = k.map(Some);
            }
            return Some((cmd, learned.is_some()));
        }
        if let Some(test) = self
            .self_test
            .as_mut()
            .filter(|r| r.state() == RoutineState::Running)
        {
            if !holds(SELF_TEST) {
                test.end(RoutineState::Aborted);
            }
            let cmd = test.step(now, i);
            if let Some(passed) = test.passed() {
                self.verdict = Some(passed);
            }
            return Some((cmd, false));
        }
        None
    }

    /// What the last run of `routine` found for its result DID `did`, if it found
    /// it: a later 0x2E write does not change what a run learned.
    pub fn result(&self, routine: &str, did: &str) -> Option<f64> {
        match (routine, did) {
            (LEARN_KISS, "Clutch1KissPoint") => self.learn.as_ref()?.found()[0],
            (LEARN_KISS, "Clutch2KissPoint") => self.learn.as_ref()?.found()[1],
            (SELF_TEST, _) => self.self_test_value(did),
            _ => None,
        }
    }

    /// The value of a self-test result DID (description: ActuatorNSelfTest,
    /// ActuatorNTravelTime [ms], ActuatorNPeakCurrent [A]): 255 and 0 before any
    /// result.
    pub fn self_test_value(&self, did: &str) -> Option<f64> {
        let (k, what) = match did.strip_prefix("Actuator")?.split_at(1) {
            ("1", w) => (0, w),
            ("2", w) => (1, w),
            _ => return None,
        };
        let r = self.self_test.as_ref().and_then(|t| t.results()[k]);
        Some(match (what, r) {
            ("SelfTest", Some(r)) => f64::from(r.verdict.code()),
            ("SelfTest", None) => 255.0,
            ("TravelTime", r) => r.map_or(0.0, |r| r.travel.as_secs_f64() * 1e3),
            ("PeakCurrent", r) => r.map_or(0.0, |r| r.peak_current_a),
            _ => return None,
        })
    }
}
