//! Safety invariants over random driver inputs and communication faults.
//!
//! Each case is a random drive (selector P/R/N/D/M, throttle and brake in random
//! segments) with random windows in which the plant's frames are lost, run in
//! lockstep through the real TCU and plant cores. Checked on the frames alone:
//! - both clutches open in P and N once the neutral release is over, and within three
//!   cycles of losing the plant;
//! - no tie-up: both clutches carry force only around a shift's torque phase;
//! - reverse is never engaged above walking speed;
//! - no downshift whose new gear would over-rev the engine.
use dct_core::{Frame, Node, Timestamp};
use dct_dbc::{decode, Messages};
use dct_plant::simple::SimpleDrivelineParams;
use embedded_can::Frame as _;
use proptest::prelude::*;
use std::time::Duration;

/// A node whose frames are lost on the bus during some windows.
struct Silenced<N> {
    inner: N,
    windows: Vec<(Duration, Duration)>,
    now: Duration,
}

impl<N: Node> Node for Silenced<N> {
    fn handle_frame(&mut self, now: Timestamp, f: &Frame) {
        self.now = now;
        self.inner.handle_frame(now, f)
    }
    fn handle_timeout(&mut self, now: Timestamp) {
        self.now = now;
        self.inner.handle_timeout(now)
    }
    fn poll_transmit(&mut self) -> Option<Frame> {
        loop {
            let f = self.inner.poll_transmit()?;
            if !self
                .windows
                .iter()
                .any(|(a, b)| (*a..*b).contains(&self.now))
            {
                return Some(f);
            }
        }
    }
    fn poll_timeout(&self) -> Option<Timestamp> {
        self.inner.poll_timeout()
    }
}

const REDLINE_RPM: f64 = 7000.0;
const WALKING_KMH: f64 = 7.0;
/// The calibration's neutral release (0.3 s of surplus force, then 1 s of torque), plus
/// two TCU cycles and the release's wait for the force to fall under 50 N.
const NEUTRAL_RELEASE: Duration = Duration::from_millis(1500);

#[derive(Default)]
struct Monitor {
    violations: Vec<String>,
    selector: (u8, Duration),
    plant_last: Duration,
    last_torque_phase: Option<Duration>,
    phase: u8,
    forces: [f64; 2],
    even_engaged: u8,
    output_rpm: f64,
    gear: (u8, u8),
}

impl Monitor {
    fn frame(&mut self, t: Duration, f: &Frame) {
        let Ok(m) = decode(f.id(), f.data()) else {
            return;
        };
        let from_plant = m.spec().sender == "PLANT";
        if from_plant {
            self.plant_last = t;
        }
        let p = SimpleDrivelineParams::default();
        match m {
            Messages::DrvInputs(d) => {
                let s = d.drv_selector_raw_val();
                if s != self.selector.0 {
                    self.selector = (s, t);
                }
            }
            Messages::TcuClutchCmd(c) => {
                let open = (c.tcu_c1_mode_raw_val(), c.tcu_c2_mode_raw_val()) == (0, 0);
                let p_or_n = matches!(self.selector.0, 0 | 2);
                // A clutch that carried torque is let go along the neutral release
                // (the calibration's 1 s), not dumped; after it and two cycles, both
                // are open.
                if p_or_n && t >= self.selector.1 + NEUTRAL_RELEASE && !open {
                    self.violations
                        .push(format!("{t:?}: clutch commanded in P/N"));
                }
                if t >= self.plant_last + Duration::from_millis(30) && !open {
                    self.violations.push(format!(
                        "{t:?}: clutch commanded {:?} after the plant was lost",
                        t - self.plant_last
                    ));
                }
            }
            Messages::TcuStatus(s) => {
                self.phase = s.tcu_shift_phase_raw_val();
                if matches!(self.phase, 1 | 2) {
                    self.last_torque_phase = Some(t);
                }
                let g = (s.tcu_gear_actual_raw_val(), s.tcu_gear_target_raw_val());
                if g != self.gear && (1..=6).contains(&g.1) && g.1 < g.0 {
                    let i = usize::from(g.1 - 1);
                    let rpm = self.output_rpm * p.ratios[i] * p.final_drive[i];
                    if rpm > REDLINE_RPM {
                        self.violations.push(format!(
                            "{t:?}: downshift {} -> {} at {rpm:.0} rpm",
                            g.0, g.1
                        ));
                    }
                }
                self.gear = g;
            }
            Messages::Act1Status(a) => self.forces[0] = f64::from(a.act1_normal_force()),
            Messages::Act2Status(a) => {
                self.forces[1] = f64::from(a.act2_normal_force());
                let both = self.forces.iter().all(|f| *f > 100.0);
                let near_overlap = self
                    .last_torque_phase
                    .is_some_and(|lt| t <= lt + Duration::from_millis(250));
                if both && !near_overlap {
                    self.violations
                        .push(format!("{t:?}: tie-up, forces {:?}", self.forces));
                }
            }
            Messages::DctStatus(d) => {
                self.output_rpm = f64::from(d.dct_output_speed());
                let even = d.dct_even_gear_engaged_raw_val();
                if even == 7
                    && self.even_engaged != 7
                    && f64::from(d.dct_vehicle_speed()) > WALKING_KMH
                {
                    self.violations.push(format!(
                        "{t:?}: reverse engaged at {} km/h",
                        d.dct_vehicle_speed()
                    ));
                }
                self.even_engaged = even;
            }
            _ => {}
        }
    }
}

fn segment() -> impl Strategy<Value = (u64, u8, f64, f64)> {
    (
        300u64..3000,
        0u8..5,
        0.0..100.0f64,
        prop_oneof![Just(0.0), 0.0..100.0f64],
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn random_drives_and_faults_keep_the_invariants(
        segments in prop::collection::vec(segment(), 1..10),
        silences in prop::collection::vec((0u64..20_000, 50u64..1500), 0..3),
    ) {
        let mut t = Duration::ZERO;
        let mut steps = vec![];
        for (ms, sel, thr, brk) in &segments {
            steps.push((t, *sel, *thr, *brk));
            t += Duration::from_millis(*ms);
        }
        let end = t + Duration::from_secs(1);
        let windows = silences
            .iter()
            .map(|(a, l)| (Duration::from_millis(*a), Duration::from_millis(a + l)))
            .collect();
        let mut plant = Silenced { inner: dct_plant::SimplePlant::simple(), windows, now: Duration::ZERO };
        let mut tcu = dct_tcu::Tcu::default();
        let mut mon = Monitor::default();
        dct_sim::run_scenario(dct_sim::DriverScript { steps, paddles: Vec::new() }, &mut tcu, &mut plant, end, |t, f| mon.frame(t, f))
            .unwrap();
        prop_assert!(mon.violations.is_empty(), "{:?}", &mon.violations[..mon.violations.len().min(5)]);
    }
}
