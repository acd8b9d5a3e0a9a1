//! The paper's 1 -> 2 upshift at 25 % throttle in closed loop: the TCU core and the
//! paper plant (two force-aided lever actuators + the 4-DOF driveline) stepped together
//! in virtual time, sampled every millisecond. `dct-paper shift` draws the paper's
//! Figures 21 and 22 from these traces.
//!
//! The two cores exchange their DBC frames in memory (the [`Lockstep`] of `dct-io`,
//! no transport, no clock), so the TCU sees exactly the quantised values it would see
//! on vcan0; the samples come straight from the models (motor angle reference,
//! electrical power, vehicle speed at full precision), which the bus does not carry.
//!
//! Definitions used by the tests (`sim/tests/paper_shift.rs`) and the report:
//! - **phase durations**: from the instant the TCU's shift phase becomes Fill, Torque,
//!   Inertia, End and Idle again (the strategy's own state, sampled every 1 ms);
//!   the shift time is fill + torque + inertia, as the paper counts its 0.9 s.
//! - **phases from the physics** ([`PhysicalPhases`]): the torque phase from the first
//!   on-coming clutch torque to the off-going clutch's zero torque, the inertia phase
//!   from the on-coming clutch's slip reversal (its slip stops growing with the car and
//!   starts to fall: the largest slip between the first on-coming torque and the
//!   synchronisation) to the synchronisation (the on-coming slip reaches zero), all from
//!   the driveline's clutch torques and speeds, sampled every 1 ms. They do not read the
//!   TCU's timers, so they can disagree with them.
//! - **jerk**: the vehicle's longitudinal acceleration (derivative of the vehicle speed)
//!   low-pass filtered as a passenger feels it (2nd-order Butterworth, 10 Hz), then
//!   differentiated.
//! - **motor power of the on-coming clutch**: the electrical input power `u i` of its
//!   motor (`ActuatorWithController::electrical_power_w`, bridge voltage times armature
//!   current); its mean absolute value over the shift (fill start to the end of the End
//!   phase) with and without the assist spring.
use crate::{Drive, DriverScript, ScriptedDriver};
use dct_actuator::Variant;
use dct_core::Node;
use dct_io::run::Lockstep;
use dct_io::BusError;
use dct_plant::force_aided::{paper_plant, PaperPlant};
use dct_tcu::strategy::{Calibration, Phase};
use std::time::Duration;

/// Sampling period of the trace [s].
pub const SAMPLE_S: f64 = 1e-3;

/// Cut-off of the comfort filter on the vehicle acceleration [Hz].
pub const COMFORT_FILTER_HZ: f64 = 10.0;

/// One millisecond of the closed loop.
#[derive(Debug, Clone, Copy, Default)]
pub struct Sample {
    pub t: f64,
    pub phase: u8,
    pub gear_actual: u8,
    pub gear_target: u8,
    /// Per clutch (0: clutch 1, odd gears; 1: clutch 2, even gears).
    pub angle_ref_rad: [f64; 2],
    pub angle_rad: [f64; 2],
    pub current_a: [f64; 2],
    pub speed_rad_s: [f64; 2],
    /// Electrical input power u i [W] (negative: the motor feeds the supply back).
    pub electrical_w: [f64; 2],
    /// Mechanical output power of the motor, electromagnetic torque x speed [W].
    pub mechanical_w: [f64; 2],
    pub normal_force_n: [f64; 2],
    pub clutch_torque_nm: [f64; 2],
    pub engine_rpm: f64,
    pub engine_torque_nm: f64,
    pub input_rpm: [f64; 2],
    /// Torque in the half shafts [Nm].
    pub output_torque_nm: f64,
    pub vehicle_mps: f64,
    /// `TCU_ShiftRefused` (raw).
    pub refused: u8,
    /// Gears the synchronisers hold (odd, even shaft).
    pub engaged: [u8; 2],
}

/// A closed-loop run.
#[derive(Debug, Clone)]
pub struct Trace {
    pub variant: Variant,
    pub samples: Vec<Sample>,
}

/// The TCU calibration for the paper plant: the default one, with
/// - the fill aimed at the force-aided actuator's kiss point (the vehicle profile's,
///   not the simple actuator's), with a profile: aim 3 rad beyond it until the motor is within
///   4.7 rad of it (its reported angle extrapolated to now with its reported speed, so
///   the braking point does not depend on the phase of the plant's status within the
///   TCU's cycle), then at it. The position loop then runs at its 8 A limit through the
///   clearance and brakes (negative current) before the plates touch, as the paper
///   describes; aiming at the kiss point from the start lets the loop creep in and
///   the fill takes 140 ms, and aiming beyond it for longer makes the plates touch hard.
///   The minimum-time (bang-bang at 8 A) travel over 8.3 rad is ~100 ms, the paper's fill.
/// - a 0.7 s planned inertia phase: the half-cosine slip plan enters the 40 rpm
///   synchronisation band at about 85 % of its length, so the phase lasts ~0.6 s.
/// - the off-going clutch released in position mode, its motor angle moving steadily
///   from the holding force's 36 rad to the kiss point in 0.24 s (the fill and the
///   torque phase less its ~60 ms lag): 28 rad cannot be covered by a force ramp in the
///   0.1 s fill without the position loop overshooting into the clearance (a torque
///   hole: 16 m/s^3 of jerk), and a release that ends with the torque phase leaves the
///   clutch still closed when the inertia phase starts (9 m/s^3).
/// - a 0.3 s end phase: clamping from ~1000 N to the 3000 N holding force (10 -> 36 rad)
///   in 0.1 s needs ~260 rad/s and draws ~56 W; over 0.3 s it stays under 50 W. The
///   paper's 0.9 s shift time does not include the end phase.
///
/// The kiss point is the vehicle profile's, the one the `tcu` binary uses, for both
/// variants: the TCU does not know whether the spring is fitted.
pub fn paper_calibration(_variant: Variant) -> Calibration {
    Calibration::force_aided()
}

/// Runs the paper's manoeuvre (P, D at 0.5 s, 25 % throttle from 1 s) with the
/// paper plant of `variant` until the 1 -> 2 shift has been over for `after` (or
/// until `max`), sampling every millisecond.
pub fn run_upshift(variant: Variant, after: Duration, max: Duration) -> Result<Trace, BusError> {
    run_upshift_with(variant, paper_calibration(variant), after, max)
}

/// [`run_upshift`] with a given TCU calibration.
pub fn run_upshift_with(
    variant: Variant,
    cal: Calibration,
    after: Duration,
    max: Duration,
) -> Result<Trace, BusError> {
    let mut done_at: Option<Duration> = None;
    run_sampled(
        variant,
        cal,
        DriverScript::upshift(25.0),
        Duration::from_millis(1),
        max,
        |now, s| {
            if done_at.is_none() && s.gear_actual == 2 && s.phase == Phase::Idle.raw() {
                done_at = Some(now);
            }
            done_at.is_some_and(|d| now >= d + after)
        },
    )
}

/// Runs `script` with the paper plant of `variant` and the TCU calibrated by `cal`
/// until `duration`, sampling every `every` (the plant integrates at its own step).
pub fn run_script(
    variant: Variant,
    cal: Calibration,
    script: impl Drive,
    duration: Duration,
    every: Duration,
) -> Result<Trace, BusError> {
    run_sampled(variant, cal, script, every, duration, |_, _| false)
}

/// The closed loop (driver, TCU, paper plant in lockstep), sampled every `every` until
/// `max` or until `stop` says so after a sample.
fn run_sampled(
    variant: Variant,
    cal: Calibration,
    script: impl Drive,
    every: Duration,
    max: Duration,
    stop: impl FnMut(Duration, &Sample) -> bool,
) -> Result<Trace, BusError> {
    let run = ClosedLoop {
        variant,
        plant: paper_plant(variant),
        cal,
        every,
        max,
    };
    run.sampled(script, stop, |_, _| {})
}

/// A closed loop to run: the paper plant as given (its variant, for the trace), the TCU's
/// calibration, the sampling period and the longest run.
pub struct ClosedLoop {
    pub variant: Variant,
    pub plant: PaperPlant,
    pub cal: Calibration,
    pub every: Duration,
    pub max: Duration,
}

impl ClosedLoop {
    /// Runs `script` against the TCU and the plant in lockstep, sampled every `every`
    /// until `max` or until `stop` says so after a sample; every frame sent goes to
    /// `sink` (a candump log, or nothing).
    pub fn sampled(
        self,
        script: impl Drive,
        mut stop: impl FnMut(Duration, &Sample) -> bool,
        mut sink: impl FnMut(Duration, &dct_core::Frame),
    ) -> Result<Trace, BusError> {
        let ClosedLoop {
            variant,
            mut plant,
            cal,
            every,
            max,
        } = self;
        let mut tcu = dct_tcu::Tcu::new(cal);
        let mut driver = ScriptedDriver::new(script);
        let mut ls = Lockstep::new(3);
        let mut now = Duration::ZERO;
        let mut samples =
            Vec::with_capacity((max.as_nanos() / every.as_nanos().max(1)) as usize + 1);
        while now < max {
            now += every;
            ls.run_until(&mut [&mut driver, &mut tcu, &mut plant], now, &mut sink)?;
            // Bring the physics to `now` (the plant integrates lazily, at its events).
            plant.handle_timeout(now);
            let s = sample(now, &tcu, &plant);
            samples.push(s);
            if stop(now, &s) {
                break;
            }
        }
        Ok(Trace { variant, samples })
    }
}

fn sample(now: Duration, tcu: &dct_tcu::Tcu, plant: &PaperPlant) -> Sample {
    let out = tcu.strategy().outputs();
    let d = plant.driveline();
    let mut s = Sample {
        t: now.as_secs_f64(),
        phase: out.phase.raw(),
        gear_actual: out.gear_actual,
        gear_target: out.gear_target,
        engine_rpm: d.engine_rpm,
        engine_torque_nm: d.engine_torque_nm,
        input_rpm: d.input_rpm,
        output_torque_nm: d.output_torque_nm,
        clutch_torque_nm: d.clutch_torque_nm,
        vehicle_mps: plant.driveline_model().vehicle_speed_mps(),
        refused: out.refused.raw(),
        engaged: d.engaged,
        ..Sample::default()
    };
    for k in 0..2 {
        if let Some(a) = plant.actuator_model(k) {
            let a = &a.inner;
            s.angle_ref_rad[k] = a.motor_angle_ref_rad();
            s.angle_rad[k] = a.motor_angle_rad();
            s.current_a[k] = a.motor_current_a();
            s.speed_rad_s[k] = a.motor_speed_rad_s();
            s.electrical_w[k] = a.electrical_power_w();
            s.mechanical_w[k] = a.motor_torque_nm() * a.motor_speed_rad_s();
            s.normal_force_n[k] = a.normal_force_n();
        }
    }
    s
}

/// Instants [s] at which the 1 -> 2 shift entered Fill, Torque, Inertia, End, and
/// finished (gear 2, phase Idle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShiftTimes {
    pub fill: f64,
    pub torque: f64,
    pub inertia: f64,
    pub end: f64,
    pub done: f64,
}

impl ShiftTimes {
    pub fn fill_s(&self) -> f64 {
        self.torque - self.fill
    }
    pub fn torque_s(&self) -> f64 {
        self.inertia - self.torque
    }
    pub fn inertia_s(&self) -> f64 {
        self.end - self.inertia
    }
    pub fn end_s(&self) -> f64 {
        self.done - self.end
    }
    /// Fill + torque + inertia: the paper's 0.9 s.
    pub fn shift_s(&self) -> f64 {
        self.end - self.fill
    }
}

/// A clutch carries torque from this magnitude on [Nm]: above the solver's rounding
/// (an open clutch reports exactly 0) and far below the ~70 Nm of the shift, so an
/// instant found with it is within one sample of the first (or last) torque.
pub const CARRYING_NM: f64 = 1.0;

/// Instants [s] of the 1 -> 2 shift measured from the driveline, not from the TCU.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhysicalPhases {
    /// First sample at or after the fill's start with the on-coming clutch carrying torque.
    pub torque_start: f64,
    /// First sample after that with the off-going clutch carrying none.
    pub torque_end: f64,
    /// The on-coming slip's reversal: its largest value from `torque_start` to `sync`.
    pub inertia_start: f64,
    /// First sample after `torque_end` with the on-coming slip at zero or below.
    pub sync: f64,
}

impl PhysicalPhases {
    pub fn torque_s(&self) -> f64 {
        self.torque_end - self.torque_start
    }
    pub fn inertia_s(&self) -> f64 {
        self.sync - self.inertia_start
    }
}

impl Trace {
    /// The 1 -> 2 shift's torque and inertia phases measured from the physics (clutch 2
    /// on-coming, clutch 1 off-going), searched from the TCU's fill start `from` on.
    pub fn physical_phases(&self, from: f64) -> Option<PhysicalPhases> {
        let (off, on) = (0, 1);
        let slip = |s: &Sample| s.engine_rpm - s.input_rpm[on];
        let after = |t: f64| self.samples.iter().filter(move |s| s.t >= t);
        let torque_start = after(from)
            .find(|s| s.clutch_torque_nm[on].abs() >= CARRYING_NM)?
            .t;
        let torque_end = after(torque_start)
            .find(|s| s.clutch_torque_nm[off].abs() < CARRYING_NM)?
            .t;
        let sync = after(torque_end).find(|s| slip(s) <= 0.0)?.t;
        let inertia_start = self.samples[self.window(torque_start, sync)]
            .iter()
            .max_by(|a, b| slip(a).total_cmp(&slip(b)))?
            .t;
        Some(PhysicalPhases {
            torque_start,
            torque_end,
            inertia_start,
            sync,
        })
    }

    /// The phase instants of the first 1 -> 2 shift, if it ran to completion: the
    /// samples' gears and phase through the log analyser's definition of a shift
    /// ([`crate::analysis::find_shifts`]), sampled every millisecond.
    pub fn shift_times(&self) -> Option<ShiftTimes> {
        let rows = self.samples.iter().map(|s| crate::analysis::StatusRow {
            t: s.t,
            actual: s.gear_actual,
            target: s.gear_target,
            phase: s.phase,
        });
        let shift = crate::analysis::find_shifts(rows)
            .into_iter()
            .find(|s| (s.from_gear, s.to_gear) == (1, 2))
            .filter(|s| s.completed)?;
        let start = |p: Phase| {
            shift
                .phase(&crate::analysis::phase_name(p.raw()))
                .map(|p| p.start)
        };
        Some(ShiftTimes {
            fill: start(Phase::Fill)?,
            torque: start(Phase::Torque)?,
            inertia: start(Phase::Inertia)?,
            end: start(Phase::End)?,
            done: shift.end?,
        })
    }

    /// Vehicle acceleration [m/s^2] per sample, raw (backward difference of the speed).
    pub fn acceleration(&self) -> Vec<f64> {
        let mut a = Vec::with_capacity(self.samples.len());
        for (i, s) in self.samples.iter().enumerate() {
            let prev = if i == 0 { s } else { &self.samples[i - 1] };
            a.push((s.vehicle_mps - prev.vehicle_mps) / SAMPLE_S);
        }
        a
    }

    /// Acceleration through the comfort filter [m/s^2].
    pub fn comfort_acceleration(&self) -> Vec<f64> {
        butterworth2(&self.acceleration(), COMFORT_FILTER_HZ, 1.0 / SAMPLE_S)
    }

    /// Jerk [m/s^3]: the derivative of the comfort-filtered acceleration.
    pub fn jerk(&self) -> Vec<f64> {
        let a = self.comfort_acceleration();
        let mut j = vec![0.0; a.len()];
        for i in 1..a.len() {
            j[i] = (a[i] - a[i - 1]) / SAMPLE_S;
        }
        j
    }

    /// Samples with `from <= t <= to`, as an index range.
    pub fn window(&self, from: f64, to: f64) -> std::ops::Range<usize> {
        let a = self.samples.partition_point(|s| s.t < from);
        let b = self.samples.partition_point(|s| s.t <= to);
        a..b
    }

    /// Largest |jerk| [m/s^3] between `from` and `to` [s].
    pub fn peak_jerk(&self, from: f64, to: f64) -> f64 {
        let j = self.jerk();
        j[self.window(from, to)]
            .iter()
            .fold(0.0f64, |m, x| m.max(x.abs()))
    }

    /// Mean |electrical power| [W] of clutch `k`'s motor between `from` and `to`.
    pub fn mean_abs_power_w(&self, k: usize, from: f64, to: f64) -> f64 {
        let w = &self.samples[self.window(from, to)];
        if w.is_empty() {
            return 0.0;
        }
        w.iter().map(|s| s.electrical_w[k].abs()).sum::<f64>() / w.len() as f64
    }

    /// Largest electrical power drawn [W] (u i, positive: from the supply) by clutch
    /// `k`'s motor between `from` and `to`.
    pub fn peak_electrical_w(&self, k: usize, from: f64, to: f64) -> f64 {
        self.samples[self.window(from, to)]
            .iter()
            .fold(0.0f64, |m, s| m.max(s.electrical_w[k]))
    }

    /// Largest mechanical output power [W] (torque x speed) of clutch `k`'s motor.
    pub fn peak_mechanical_w(&self, k: usize, from: f64, to: f64) -> f64 {
        self.samples[self.window(from, to)]
            .iter()
            .fold(0.0f64, |m, s| m.max(s.mechanical_w[k]))
    }
}

/// Second-order Butterworth low-pass (bilinear transform, prewarped), run forward from
/// rest at the first value.
pub fn butterworth2(x: &[f64], fc_hz: f64, fs_hz: f64) -> Vec<f64> {
    let k = (std::f64::consts::PI * fc_hz / fs_hz).tan();
    let q = std::f64::consts::FRAC_1_SQRT_2;
    let norm = 1.0 / (1.0 + k / q + k * k);
    let b0 = k * k * norm;
    let b1 = 2.0 * b0;
    let b2 = b0;
    let a1 = 2.0 * (k * k - 1.0) * norm;
    let a2 = (1.0 - k / q + k * k) * norm;
    let x0 = x.first().copied().unwrap_or(0.0);
    let (mut x1, mut x2, mut y1, mut y2) = (x0, x0, x0, x0);
    x.iter()
        .map(|&xi| {
            let y = b0 * xi + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2;
            x2 = x1;
            x1 = xi;
            y2 = y1;
            y1 = y;
            y
        })
        .collect()
}

/// The numbers of one figure run, for the command's summary and the tests.
#[derive(Debug, Clone)]
pub struct Summary {
    pub times: ShiftTimes,
    pub times_no_spring: ShiftTimes,
    /// The same shifts' phases measured from the driveline.
    pub physics: PhysicalPhases,
    pub physics_no_spring: PhysicalPhases,
    pub peak_jerk: f64,
    pub mean_power_w: f64,
    pub mean_power_no_spring_w: f64,
    pub peak_electrical_w: f64,
    pub peak_electrical_no_spring_w: f64,
    pub peak_mechanical_w: f64,
}

impl Summary {
    /// 1 - mean|P| with the spring / mean|P| without it.
    pub fn power_saving(&self) -> f64 {
        1.0 - self.mean_power_w / self.mean_power_no_spring_w
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let t = &self.times;
        writeln!(
            f,
            "1 -> 2 at 25 % (force-aided): fill {:.3} s, torque {:.3} s, inertia {:.3} s, \
             end {:.3} s; shift (fill+torque+inertia) {:.3} s (paper 0.1/0.2/0.6, 0.9 s)",
            t.fill_s(),
            t.torque_s(),
            t.inertia_s(),
            t.end_s(),
            t.shift_s()
        )?;
        let n = &self.times_no_spring;
        writeln!(
            f,
            "                    (no spring): fill {:.3} s, torque {:.3} s, inertia {:.3} s, \
             end {:.3} s; shift {:.3} s",
            n.fill_s(),
            n.torque_s(),
            n.inertia_s(),
            n.end_s(),
            n.shift_s()
        )?;
        for (name, p) in [
            ("with spring", &self.physics),
            ("no spring", &self.physics_no_spring),
        ] {
            writeln!(
                f,
                "from the physics ({name}): torque phase {:.3} s (first on-coming torque at \
                 {:.3} s to the off-going clutch's zero torque), inertia phase {:.3} s (slip \
                 reversal at {:.3} s to synchronisation at {:.3} s)",
                p.torque_s(),
                p.torque_start,
                p.inertia_s(),
                p.inertia_start,
                p.sync
            )?;
        }
        writeln!(
            f,
            "peak jerk (10 Hz comfort-filtered), fill start to 0.5 s after the shift: {:.2} m/s^3",
            self.peak_jerk
        )?;
        writeln!(
            f,
            "on-coming motor mean |u i| over the shift: {:.2} W with spring, {:.2} W without: \
             {:.1} % lower (paper ~30 %)",
            self.mean_power_w,
            self.mean_power_no_spring_w,
            100.0 * self.power_saving()
        )?;
        write!(
            f,
            "on-coming motor peak electrical power u i: {:.1} W with spring, {:.1} W without; \
             peak mechanical output: {:.1} W",
            self.peak_electrical_w, self.peak_electrical_no_spring_w, self.peak_mechanical_w
        )
    }
}

/// Runs both variants and computes the summary (clutch 2 is the on-coming clutch).
pub fn summarise(with: &Trace, without: &Trace) -> Option<Summary> {
    let t = with.shift_times()?;
    let n = without.shift_times()?;
    Some(Summary {
        times: t,
        times_no_spring: n,
        physics: with.physical_phases(t.fill)?,
        physics_no_spring: without.physical_phases(n.fill)?,
        peak_jerk: with.peak_jerk(t.fill, t.done + 0.5),
        mean_power_w: with.mean_abs_power_w(1, t.fill, t.done),
        mean_power_no_spring_w: without.mean_abs_power_w(1, n.fill, n.done),
        peak_electrical_w: with.peak_electrical_w(1, t.fill, t.done),
        peak_electrical_no_spring_w: without.peak_electrical_w(1, n.fill, n.done),
        peak_mechanical_w: with.peak_mechanical_w(1, t.fill, t.done),
    })
}

/// Runs the shift with and without the spring.
pub fn run_both() -> Result<(Trace, Trace), BusError> {
    run_both_with(&|v| paper_calibration(v))
}

/// [`run_both`] with a calibration per variant.
pub fn run_both_with(cal: &dyn Fn(Variant) -> Calibration) -> Result<(Trace, Trace), BusError> {
    let after = Duration::from_millis(1000);
    let max = Duration::from_secs(20);
    Ok((
        run_upshift_with(Variant::ForceAided, cal(Variant::ForceAided), after, max)?,
        run_upshift_with(Variant::NoSpring, cal(Variant::NoSpring), after, max)?,
    ))
}
