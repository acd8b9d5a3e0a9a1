//! The TCU core: a deterministic state machine fed with time and frames.
//!
//! [`Tcu`] implements [`dct_core::Node`]: it decodes `DRV_Inputs` and the plant's
//! status frames into [`strategy::Inputs`], runs the [`strategy::Strategy`] once per
//! `TCU_ClutchCmd` cycle, and encodes the commands and its status into the frames of
//! the DBC at their DBC cycle times. What it detects (losses, DTCs, phase changes,
//! refused requests, E2E drops) comes out as [`dct_core::Event`]s. No sockets,
//! threads, clocks or logging: the `tcu` binary (crate dct-nodes) owns those.
#![forbid(unsafe_code)]

pub mod diag;
pub mod dtc;
pub mod force_check;
pub mod kiss_learn;
pub mod nvm;
pub mod plausibility;
mod routines;
pub mod schedule;
pub mod self_test;
pub mod speed_check;
pub mod strategy;
pub mod two_frames;

use dct_core::supervision::{RxMonitor, Transition};
use dct_core::timer::{Timer, TimerTable};
use dct_core::{Event, EventKind, EventQueue, Frame, Node, Timestamp};
use dct_dbc::e2e::{self, AliveCounter};
use dct_dbc::*;
use diag::{Diagnostics, Live};
use dtc::{Change, Dtc, DtcMemory, Snapshot, Test};
use plausibility::{GearCheck, Verdict};
use speed_check::{Beyond, EngineReading, EngineStatus, StatusSpeeds};
use std::collections::VecDeque;
use strategy::{Calibration, ClutchCmd, Inputs, Selector, ShiftRequest, Strategy, NEUTRAL};
use two_frames::TwoFrames;

/// What this node counted of the frames it received.
pub use dct_dbc::RxStats;

/// The messages the TCU supervises and checks (E2E), in the order of `Tcu::monitors`
/// and `Tcu::e2e`.
const MONITORED: [&str; 5] = [
    "DRV_Inputs",
    "ENG_Status",
    "DCT_Status",
    "ACT1_Status",
    "ACT2_Status",
];
const DRV: usize = 0;
const ENG: usize = 1;
const DCT: usize = 2;
/// ACT1_Status; ACT2_Status follows it.
const ACT1: usize = 3;

/// The TCU's cyclic work, each at its message's DBC cycle time, handled in this order
/// when due at the same instant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Tx {
    /// A strategy step and `TCU_ClutchCmd`.
    Control,
    Status,
    Diag,
    GearCmd,
}

impl Timer for Tx {
    const ALL: &'static [Self] = &[Tx::Control, Tx::Status, Tx::Diag, Tx::GearCmd];
    fn index(self) -> usize {
        self as usize
    }
}

/// The TCU node.
pub struct Tcu {
    strategy: Strategy,
    inputs: Inputs,
    /// When the last ACT1_Status and ACT2_Status arrived.
    act_rx: [Timestamp; 2],
    timers: TimerTable<Tx>,
    clutch_counter: AliveCounter,
    gear_counter: AliveCounter,
    /// One profile 1 receiver per monitored message.
    e2e: [e2e::Receiver; 5],
    /// The plant's engaged gears against the TCU's own gear commands.
    gears: GearCheck,
    monitors: [RxMonitor; 5],
    dtc: DtcMemory,
    tx: VecDeque<Frame>,
    rx: RxStats,
    events: EventQueue,
    /// (actual gear, target gear, phase) last reported as an event.
    shift_state: (u8, u8, u8),
    refused: u8,
    diag: Diagnostics,
    /// After an ECUReset hardReset: silent (no frames out, none taken) until then.
    rebooting_until: Option<Timestamp>,
    /// Both shafts' last reports were plausible (GearImplausible not failing).
    gears_plausible: bool,
    /// The lever's last position was SNA (read as N).
    lever_sna: bool,
    /// The raw lever position (DRV_Selector) and paddle request (DRV_ShiftRequest)
    /// acted on: a new one is acted on when two frames in a row carry it (two_frames).
    lever: TwoFrames,
    request: TwoFrames,
    /// The engine's speed and torque acted on and last seen (speed_check).
    engine_status: EngineStatus,
    /// Which clutch a tester controlled (0x2F) at the last control step, and which
    /// are being handed back: their shafts stay in neutral and the clutch open until
    /// the plant reports it open, so no gear goes in under a pressed clutch.
    io_last: [bool; 2],
    io_hand_back: [bool; 2],
    /// The clutch commands of the last TCU_ClutchCmd, and since when each clutch has
    /// been commanded open (None: it is not).
    clutch_sent: [ClutchCmd; 2],
    open_since: [Option<Timestamp>; 2],
    /// Per actuator: the clamp force [N] its last frame said a clutch the TCU holds open
    /// has, not acted on until the next frame repeats it (force_check::clamp_unconfirmed).
    clamp_pending: [Option<f64>; 2],
    /// The diagnostic port's generation (what it persists) the strategy last took
    /// its written and learned values from.
    calibration_taken: u64,
}

impl Tcu {
    pub fn new(cal: Calibration) -> Self {
        let diag = Diagnostics::default();
        Tcu {
            strategy: Strategy::new(cal),
            inputs: Inputs::default(),
            act_rx: [Timestamp::ZERO; 2],
            timers: TimerTable::all_at(Timestamp::ZERO),
            clutch_counter: AliveCounter::default(),
            gear_counter: AliveCounter::default(),
            e2e: [
                e2e::Receiver::for_message::<DrvInputs>(),
                e2e::Receiver::for_message::<EngStatus>(),
                e2e::Receiver::for_message::<DctStatus>(),
                e2e::Receiver::for_message::<Act1Status>(),
                e2e::Receiver::for_message::<Act2Status>(),
            ],
            gears: GearCheck::default(),
            monitors: [
                RxMonitor::for_cycle(DrvInputs::CYCLE),
                RxMonitor::for_cycle(EngStatus::CYCLE),
                RxMonitor::for_cycle(DctStatus::CYCLE),
                RxMonitor::for_cycle(Act1Status::CYCLE),
                RxMonitor::for_cycle(Act2Status::CYCLE),
            ],
            dtc: DtcMemory::new(diag.server().description().aging_cycles),
            tx: VecDeque::new(),
            rx: RxStats::default(),
            events: EventQueue::default(),
            shift_state: (0, 0, 0),
            refused: 0,
            diag,
            rebooting_until: None,
            gears_plausible: true,
            lever_sna: false,
            lever: TwoFrames::new(u8::from(DrvInputsDrvSelector::P)),
            request: TwoFrames::new(u8::from(DrvInputsDrvShiftRequest::None)),
            engine_status: EngineStatus::default(),
            io_last: [false; 2],
            io_hand_back: [false; 2],
            clutch_sent: [ClutchCmd::Open; 2],
            open_since: [Some(Timestamp::ZERO); 2],
            clamp_pending: [None; 2],
            calibration_taken: 0,
        }
    }

    /// What the TCU currently believes about the driver and the plant.
    pub fn inputs(&self) -> &Inputs {
        &self.inputs
    }

    pub fn strategy(&self) -> &Strategy {
        &self.strategy
    }

    pub fn rx_stats(&self) -> RxStats {
        self.rx
    }

    /// The fault memory.
    pub fn dtcs(&self) -> &DtcMemory {
        &self.dtc
    }

    /// Changes so far of what the non-volatile memory keeps ([`Tcu::nvm`]): the
    /// owner of the file writes it when this moves.
    pub fn nvm_generation(&self) -> u64 {
        self.dtc.generation() + self.diag.generation()
    }

    /// The non-volatile memory image of now.
    pub fn nvm(&self) -> nvm::Nvm {
        let (written, learned) = (self.diag.written(), self.diag.learned_kiss());
        nvm::Nvm {
            format: nvm::FORMAT,
            vin: self.diag.identity().vin.clone(),
            kiss_angle_rad: written.kiss_angle_rad,
            torque_phase_ms: written.torque_phase_ms,
            inertia_phase_ms: written.inertia_phase_ms,
            learned_kiss_rad: learned[0].zip(learned[1]).map(|(a, b)| [a, b]),
            dtcs: (self.dtc.records().iter())
                .map(|r| nvm::StoredDtc {
                    code: r.code,
                    status: r.status,
                    occurrences: r.occurrences,
                    aging: r.aging,
                    snapshot: r.snapshot,
                })
                .collect(),
        }
    }

    /// Starts from a non-volatile memory image read back at power-on: the fault
    /// memory as the last operation cycle left it, and a new cycle begun.
    pub fn restore(&mut self, now: Timestamp, image: &nvm::Nvm) {
        self.diag.set_vin(image.vin.clone());
        self.diag.set_written(diag::Written {
            kiss_angle_rad: image.kiss_angle_rad,
            torque_phase_ms: image.torque_phase_ms,
            inertia_phase_ms: image.inertia_phase_ms,
        });
        if let Some(k) = image.learned_kiss_rad {
            self.diag.set_learned_kiss(k.map(Some));
        }
        self.take_calibration();
        self.dtc.restore(image.dtcs.iter().map(|d| dtc::DtcRecord {
            code: d.code,
            status: d.status,
            occurrences: d.occurrences,
            aging: d.aging,
            first_seen: Timestamp::ZERO,
            last_seen: Timestamp::ZERO,
            snapshot: d.snapshot,
        }));
        self.report(Dtc::NvmCorrupt, now, false, String::new);
    }

    /// The non-volatile memory could not be read at power-on (`why`): the TCU runs
    /// on defaults; DTC NvmCorrupt fails until defaults are written.
    pub fn nvm_unreadable(&mut self, now: Timestamp, why: String) {
        self.report(Dtc::NvmCorrupt, now, true, || {
            format!("non-volatile memory unreadable: {why}")
        });
    }

    /// The owner of the non-volatile memory wrote the image ([`Tcu::nvm`]) or failed
    /// to: the test result of DTC NvmCorrupt.
    pub fn nvm_written(&mut self, now: Timestamp, result: Result<(), String>) {
        let failed = result.is_err();
        self.report(Dtc::NvmCorrupt, now, failed, || match result {
            Err(why) => format!("non-volatile memory not written: {why}"),
            Ok(()) => String::new(),
        });
    }

    /// The diagnostic port (UDS over ISO-TP).
    pub fn diagnostics(&self) -> &Diagnostics {
        &self.diag
    }

    /// The state a diagnostic request may read or change, borrowed apart from the
    /// port so that both can be handed to it.
    fn live(&mut self) -> (&mut Diagnostics, Live<'_>, &mut VecDeque<Frame>) {
        let timeouts = self.monitors.iter().map(|m| m.losses()).sum();
        let io_trusted = self.io_trusted();
        let live = Live {
            inputs: &self.inputs,
            strategy: &self.strategy,
            dtc: &mut self.dtc,
            rx: &self.rx,
            timeouts,
            io_trusted,
            clutch_sent: self.clutch_sent,
        };
        (&mut self.diag, live, &mut self.tx)
    }

    /// What a tester's adjustment (0x2F) or calibration write relies on can be
    /// trusted: the shafts' gears plausible, the lever's position known.
    fn io_trusted(&self) -> bool {
        self.gears_plausible && !self.lever_sna
    }

    /// The clutches a tester controls (0x2F) now, and those being handed back.
    fn io_control(&mut self, now: Timestamp) -> ([Option<f64>; 2], [bool; 2]) {
        let trusted = self.io_trusted();
        let stopped = self.strategy.calibration().stopped_kmh;
        let io = self.diag.io_control(now, &self.inputs, stopped, trusted);
        let open = self.strategy.calibration().interlock_force_n;
        for (k, angle) in io.iter().enumerate() {
            if self.io_last[k] && angle.is_none() {
                self.io_hand_back[k] = true;
            }
            if self.io_hand_back[k] && self.inputs.normal_force_n[k] <= open {
                self.io_hand_back[k] = false;
            }
            self.io_last[k] = angle.is_some();
        }
        (io, self.io_hand_back)
    }

    /// Counts of the E2E check of `DRV_Inputs`.
    pub fn driver_e2e(&self) -> e2e::RxCounts {
        self.e2e[DRV].counts()
    }

    /// Counts of the E2E checks of the plant's status messages: ENG_Status, DCT_Status,
    /// ACT1_Status, ACT2_Status.
    pub fn plant_e2e(&self) -> [e2e::RxCounts; 4] {
        [1, 2, 3, 4].map(|k| self.e2e[k].counts())
    }

    fn plant_ok(&self) -> bool {
        self.monitors[1..].iter().all(|m| m.is_ok())
    }

    /// Book-keeping of a valid frame of monitored message `k`.
    /// A frame of supervised message `k` that E2E did not let through.
    fn e2e_dropped(&mut self, now: Timestamp, k: usize, outcome: e2e::Outcome) {
        self.rx.e2e_dropped += 1;
        self.events.push(
            now,
            EventKind::E2eDropped {
                message: MONITORED[k],
                verdict: outcome.name(),
            },
        );
    }

    fn frame_ok(&mut self, now: Timestamp, k: usize) {
        match self.monitors[k].frame_ok(now) {
            Some(Transition::Established) => self.events.push(
                now,
                EventKind::LinkEstablished {
                    message: MONITORED[k],
                },
            ),
            Some(Transition::Recovered) => {
                let reaction = if k == DRV {
                    "following the driver again"
                } else {
                    "using the plant's status again"
                };
                self.events.push(
                    now,
                    EventKind::LossHealed {
                        message: MONITORED[k],
                        reaction,
                    },
                );
            }
            _ => {}
        }
        if k == DRV {
            self.inputs.driver_ok = self.monitors[DRV].is_ok();
        } else {
            self.inputs.plant_ok = self.plant_ok();
        }
        self.test_links(now);
    }

    /// The timeout monitors' test results: a DTC fails while a supervised message is
    /// lost, passes while all of its messages arrive (none before the first frame).
    fn test_links(&mut self, now: Timestamp) {
        use dct_core::supervision::Link;
        if !self.diag.server().dtc_setting_on() {
            return; // ControlDTCSetting off: results are not recorded
        }
        let lost = |m: &RxMonitor| m.link() == Link::Lost;
        let what = |ks: std::ops::Range<usize>, monitors: &[RxMonitor; 5]| {
            let names: Vec<String> = ks
                .filter(|k| lost(&monitors[*k]))
                .map(|k| {
                    format!(
                        "{} lost (no valid frame for {:?})",
                        MONITORED[k],
                        monitors[k].timeout()
                    )
                })
                .collect();
            names.join("; ")
        };
        for (code, ks) in [
            (Dtc::DriverInputsLost, DRV..DRV + 1),
            (Dtc::PlantStatusLost, 1..5),
        ] {
            let ms = &self.monitors[ks.clone()];
            let failed = ms.iter().any(lost);
            if !failed && !ms.iter().all(RxMonitor::is_ok) {
                continue; // not tested yet
            }
            // Named only when it newly fails (this runs at every frame).
            let detail = if failed && !self.dtc.is_active(code) {
                what(ks, &self.monitors)
            } else {
                String::new()
            };
            self.report(code, now, failed, || detail);
        }
    }

    /// Detects lost messages; on a loss the next control step runs at once, so the
    /// safe state goes out without waiting for the next cycle.
    fn supervise(&mut self, now: Timestamp) {
        for (k, name) in MONITORED.iter().enumerate() {
            if self.monitors[k].poll(now) != Some(Transition::Lost) {
                continue;
            }
            let timeout = self.monitors[k].timeout();
            let reaction = if k == DRV {
                "no throttle, no new shift"
            } else {
                "both clutches open"
            };
            self.events.push(
                now,
                EventKind::LossDetected {
                    message: name,
                    timeout,
                    reaction,
                },
            );
            if k == DRV {
                // Substitute values: no throttle, no new shifts.
                self.inputs.throttle_pct = 0.0;
                self.inputs.shift_request = ShiftRequest::None;
                self.inputs.driver_ok = false;
                // The lever's next position and the next request are confirmed
                // afresh; one waiting for its confirmation was in one frame only.
                if let Some(p) = self.lever.forget() {
                    self.lever_unconfirmed(now, p);
                }
                if let Some(r) = self.request.forget() {
                    self.request_unconfirmed(now, r);
                }
                self.request.set(u8::from(DrvInputsDrvShiftRequest::None));
            } else {
                self.inputs.plant_ok = false;
                if k == DCT {
                    // A plant that comes back may be a restarted one, in any gear.
                    self.gears.forget();
                }
                if k == ENG {
                    self.engine_status.forget();
                }
                if let Some(force_n) = k
                    .checked_sub(ACT1)
                    .and_then(|a| self.clamp_pending[a].take())
                {
                    // The clamp waiting for the next frame was in one frame only.
                    let message = MONITORED[k];
                    self.events
                        .push(now, EventKind::ClampUnconfirmed { message, force_n });
                }
            }
            // The sender may have restarted: its sequence starts over.
            self.e2e[k].resync();
            self.timers.pull_in(Tx::Control, now);
        }
    }

    /// A monitor's test result for `code` (`detail`: what failed, for the event).
    fn report(&mut self, code: Dtc, now: Timestamp, failed: bool, detail: impl FnOnce() -> String) {
        // ControlDTCSetting off: no DTC changes status (the loss events still go out).
        if !self.diag.server().dtc_setting_on() {
            return;
        }
        let test = if failed {
            Test::Failed(Snapshot::of(&self.inputs, self.strategy.outputs(), now))
        } else {
            Test::Passed
        };
        let code_raw = u16::from(code);
        match self.dtc.report(code, test, now) {
            Some(Change::Raised { occurrences }) => self.events.push(
                now,
                EventKind::DtcRaised {
                    code: code_raw,
                    occurrences,
                    detail: detail(),
                },
            ),
            Some(Change::Healed) => self
                .events
                .push(now, EventKind::DtcHealed { code: code_raw }),
            None => {}
        }
    }

    /// Whether a frame's lever position (raw DRV_Selector) may be acted on: the one
    /// acted on, or a new one the frame before carried too (two_frames). In a cangen
    /// flood one frame most likely said N in 4th at speed, and the TCU went to neutral.
    /// Until the position is confirmed nothing of the frame is acted on (its pedal
    /// values are a forgery's as well).
    fn lever_confirmed(&mut self, now: Timestamp, lever: u8) -> bool {
        let a = self.lever.admit(lever);
        if let Some(s) = a.unconfirmed {
            self.lever_unconfirmed(now, s);
        }
        a.act
    }

    /// The paddle request (raw DRV_ShiftRequest) to act on: a new one once the next
    /// frame repeats it (two_frames), so one forged frame does not shift in M.
    fn request_confirmed(&mut self, now: Timestamp, request: u8) -> u8 {
        let a = self.request.admit(request);
        if let Some(r) = a.unconfirmed {
            self.request_unconfirmed(now, r);
        }
        self.request.acted()
    }

    /// Reports a paddle request (raw) that came in one frame only.
    fn request_unconfirmed(&mut self, now: Timestamp, raw: u8) {
        let request = value_name(DrvInputs::RAW_ID, "DRV_ShiftRequest", raw);
        self.events
            .push(now, EventKind::ShiftRequestUnconfirmed { request });
    }

    /// Reports a lever position (raw) that came in one frame only.
    fn lever_unconfirmed(&mut self, now: Timestamp, raw: u8) {
        let position = value_name(DrvInputs::RAW_ID, "DRV_Selector", raw);
        self.events
            .push(now, EventKind::LeverUnconfirmed { position });
    }

    /// Whether a plant status frame's speeds (and the engine's torque, and the clamp
    /// forces) may be the plant's (speed_check, force_check); the ones that cannot are
    /// reported and not acted on.
    fn status_plausible(&mut self, now: Timestamp, msg: &Messages) -> bool {
        let (message, detail) = match msg {
            Messages::DctStatus(m) => {
                let s = StatusSpeeds {
                    engaged: [
                        m.dct_odd_gear_engaged_raw_val(),
                        m.dct_even_gear_engaged_raw_val(),
                    ],
                    input_rpm: [
                        f64::from(m.dct_input_speed1()),
                        f64::from(m.dct_input_speed2()),
                    ],
                    output_rpm: f64::from(m.dct_output_speed()),
                    vehicle_kmh: f64::from(m.dct_vehicle_speed()),
                    // A signal at its range's end may stand for more (above 240 km/h
                    // downhill the output's does): the checks leave it out.
                    saturated: [
                        m.dct_input_speed1() >= DctStatus::DCT_INPUT_SPEED1_MAX,
                        m.dct_input_speed2() >= DctStatus::DCT_INPUT_SPEED2_MAX,
                        m.dct_output_speed() >= DctStatus::DCT_OUTPUT_SPEED_MAX,
                        m.dct_vehicle_speed() >= DctStatus::DCT_VEHICLE_SPEED_MAX,
                    ],
                };
                let cal = self.strategy.calibration();
                let Some(why) =
                    speed_check::inconsistency(&s, &cal.overall_ratio, cal.tyre_radius_m)
                else {
                    return true;
                };
                ("DCT_Status", why)
            }
            Messages::Act1Status(m) => {
                let (force, angle) = (m.act1_normal_force(), m.act1_motor_angle());
                return self.force_plausible(now, 0, force, angle);
            }
            Messages::Act2Status(m) => {
                let (force, angle) = (m.act2_normal_force(), m.act2_motor_angle());
                return self.force_plausible(now, 1, force, angle);
            }
            Messages::EngStatus(m) => {
                let reading = EngineReading {
                    rpm: f64::from(m.eng_speed()),
                    torque_nm: f64::from(m.eng_torque()),
                };
                let a = self.engine_status.admit(now, reading, EngStatus::CYCLE);
                const ONCE: &str = "in one frame only (the next did not confirm the jump)";
                if let Some((v, beyond)) = a.unconfirmed {
                    let kind = match beyond {
                        Beyond::Speed => EventKind::SpeedImplausible {
                            message: "ENG_Status",
                            detail: format!("ENG_Speed {:.0} rpm {ONCE}", v.rpm),
                        },
                        Beyond::Torque => EventKind::TorqueImplausible {
                            detail: format!("ENG_Torque {:.0} Nm {ONCE}", v.torque_nm),
                        },
                    };
                    self.events.push(now, kind);
                }
                return a.act;
            }
            _ => return true,
        };
        self.events
            .push(now, EventKind::SpeedImplausible { message, detail });
        false
    }

    /// Whether actuator `k`'s status frame's clamp force may be its clutch's at its
    /// motor angle (force_check), and, on a clutch the TCU holds open, whether a clamp
    /// that was not there is repeated by the next frame; a frame that fails either is
    /// reported and not acted on.
    fn force_plausible(&mut self, now: Timestamp, k: usize, force_n: f32, angle_rad: f32) -> bool {
        let message = MONITORED[ACT1 + k];
        let force_n = f64::from(force_n);
        let pending = self.clamp_pending[k].take();
        let implausible = force_check::inconsistency(force_n, f64::from(angle_rad));
        let interlock_n = self.strategy.calibration().interlock_force_n;
        // Held open long enough that the actuator has let go (a fill the TCU aborts may
        // still cross the interlock's force for a frame or two).
        let held_open = self.open_since[k]
            .is_some_and(|since| now.saturating_sub(since) >= force_check::OPEN_SETTLED);
        let waits = implausible.is_none()
            && force_check::clamp_unconfirmed(
                held_open,
                self.monitors[ACT1 + k].is_ok(),
                self.inputs.normal_force_n[k],
                force_n,
                interlock_n,
            );
        // A frame that repeats a waiting clamp confirms it, whatever the command now.
        let repeats = pending.is_some() && implausible.is_none() && force_n > interlock_n;
        if let (Some(pending_n), false) = (pending, repeats) {
            // The next frame did not repeat the clamp: it was in one frame only.
            self.events.push(
                now,
                EventKind::ClampUnconfirmed {
                    message,
                    force_n: pending_n,
                },
            );
        }
        if let Some(detail) = implausible {
            self.events
                .push(now, EventKind::ForceImplausible { message, detail });
            return false;
        }
        if waits && pending.is_none() {
            self.clamp_pending[k] = Some(force_n);
            return false;
        }
        true
    }

    fn read(&mut self, now: Timestamp, msg: Messages) {
        let outcome = match &msg {
            Messages::DrvInputs(m) => self.e2e[DRV].check(m),
            Messages::EngStatus(m) => self.e2e[ENG].check(m),
            Messages::DctStatus(m) => self.e2e[DCT].check(m),
            Messages::Act1Status(m) => self.e2e[ACT1].check(m),
            Messages::Act2Status(m) => self.e2e[ACT1 + 1].check(m),
            _ => {
                self.rx.ignored += 1;
                return;
            }
        };
        let k = match msg {
            Messages::DrvInputs(_) => DRV,
            Messages::EngStatus(_) => ENG,
            Messages::DctStatus(_) => DCT,
            Messages::Act1Status(_) => ACT1,
            _ => ACT1 + 1,
        };
        // Only frames E2E lets through feed the timeout supervision: a stuck or forged
        // sender must not keep the link alive.
        if !outcome.act() {
            if outcome.is_start() {
                return; // the INITIAL frame only starts the sequence
            }
            self.e2e_dropped(now, k, outcome);
            return;
        }
        // Nor do speeds no gearbox or engine can have, nor clamp forces without the
        // plates touching: a persistent mismatch (a TCU calibrated for another gearbox)
        // ends in the loss's safe state, not in acting on stale values.
        if !self.status_plausible(now, &msg) {
            return;
        }
        self.frame_ok(now, k);
        let i = &mut self.inputs;
        match msg {
            Messages::DrvInputs(m) => {
                if !self.inputs.driver_ok {
                    return; // still recovering: keep the substitute values
                }
                if let DrvInputsDrvSelector::_Other(_) = m.drv_selector() {
                    // A lever position outside the table (5..14) is no position a lever
                    // reports: a corrupted frame that passed the 8-bit CRC and the counter
                    // window by chance (a cangen flood did, with raw 10, and the TCU went
                    // to N at 90 km/h). The whole frame is not acted on; SNA is.
                    self.rx.malformed += 1;
                    return;
                }
                if !self.lever_confirmed(now, m.drv_selector_raw_val()) {
                    self.request.skip();
                    return;
                }
                self.lever_sna = matches!(
                    m.drv_selector(),
                    DrvInputsDrvSelector::Sna | DrvInputsDrvSelector::_Other(_)
                );
                let i = &mut self.inputs;
                i.selector = selector_of(m.drv_selector());
                i.throttle_pct = f64::from(m.drv_throttle_pedal());
                i.brake_pct = f64::from(m.drv_brake_pedal());
                let request = self.request_confirmed(now, m.drv_shift_request_raw_val());
                self.inputs.shift_request = match request {
                    r if r == u8::from(DrvInputsDrvShiftRequest::Up) => ShiftRequest::Up,
                    r if r == u8::from(DrvInputsDrvShiftRequest::Down) => ShiftRequest::Down,
                    // None, and values outside the table: no request.
                    _ => ShiftRequest::None,
                };
            }
            Messages::EngStatus(m) => {
                i.engine_rpm = f64::from(m.eng_speed());
                i.engine_torque_nm = f64::from(m.eng_torque());
            }
            Messages::DctStatus(m) => {
                let reported = [
                    m.dct_odd_gear_engaged_raw_val(),
                    m.dct_even_gear_engaged_raw_val(),
                ];
                // A frame whose gears no command of the TCU explains is a corrupted or
                // forged one that passed the 8-bit CRC and the counter window by chance
                // (a cangen flood did: its speeds then drove the schedule to 6th at 90
                // km/h). None of it is acted on, as for an impossible lever position.
                if !self.engaged(now, reported) {
                    return;
                }
                let i = &mut self.inputs;
                i.input_rpm = [
                    f64::from(m.dct_input_speed1()),
                    f64::from(m.dct_input_speed2()),
                ];
                i.vehicle_kmh = f64::from(m.dct_vehicle_speed());
                i.output_rpm = f64::from(m.dct_output_speed());
            }
            Messages::Act1Status(m) => {
                i.motor_angle_rad[0] = f64::from(m.act1_motor_angle());
                i.motor_speed_rad_s[0] = f64::from(m.act1_motor_speed());
                self.act_rx[0] = now;
                i.normal_force_n[0] = f64::from(m.act1_normal_force());
                i.motor_current_a[0] = f64::from(m.act1_motor_current());
            }
            Messages::Act2Status(m) => {
                i.motor_angle_rad[1] = f64::from(m.act2_motor_angle());
                i.motor_speed_rad_s[1] = f64::from(m.act2_motor_speed());
                self.act_rx[1] = now;
                i.normal_force_n[1] = f64::from(m.act2_normal_force());
                i.motor_current_a[1] = f64::from(m.act2_motor_current());
            }
            _ => {}
        }
    }

    /// Takes the reported engaged gears that the TCU's own commands explain; for a
    /// shaft reporting a gear they do not, the TCU keeps its gear, raises
    /// `GearImplausible` (healed once both shafts report plausibly again) and returns
    /// false.
    fn engaged(&mut self, now: Timestamp, reported: [u8; 2]) -> bool {
        let verdicts = self.gears.check(now, reported);
        self.inputs.engaged = verdicts.map(Verdict::gear);
        let wrong: Vec<String> = verdicts
            .iter()
            .zip(["odd", "even"])
            .filter_map(|(v, shaft)| match v {
                Verdict::Implausible { reported, held } => Some(format!(
                    "{shaft} shaft reports gear {reported}, not commanded; keeping {held}"
                )),
                Verdict::Plausible(_) => None,
            })
            .collect();
        let failed = !wrong.is_empty();
        self.gears_plausible = !failed;
        self.report(Dtc::GearImplausible, now, failed, || wrong.join("; "));
        !failed
    }

    /// DtcHealed for each code whose testFailed a clear or a new operation cycle
    /// ended (the monitors' results report the rest).
    fn report_ended(&mut self, now: Timestamp) {
        for code in self.dtc.take_ended() {
            self.events.push(now, EventKind::DtcHealed { code });
        }
    }

    /// A cyclic frame goes out unless CommunicationControl disabled normal TX (the
    /// strategy and the alive counters run on meanwhile, as lost frames would).
    fn send_cyclic(&mut self, f: Frame) {
        if self.diag.server().normal_tx_enabled() {
            self.tx.push_back(f);
        }
    }

    /// Performs an ECUReset the diagnostic server asked for (its positive response
    /// is already queued): a hard reset first falls silent, a soft one restarts now.
    fn reset_if_asked(&mut self, now: Timestamp) {
        match self.diag.take_reset() {
            Some(dct_uds::Reset::Hard) => {
                let silence = self.diag.hard_reset_silence();
                self.rebooting_until = Some(now + silence);
                self.events.push(
                    now,
                    EventKind::EcuReset {
                        kind: "hard",
                        silence,
                    },
                );
            }
            Some(dct_uds::Reset::Soft) => {
                let silence = Timestamp::ZERO;
                self.events.push(
                    now,
                    EventKind::EcuReset {
                        kind: "soft",
                        silence,
                    },
                );
                self.restart(now);
            }
            None => {}
        }
    }

    /// The TCU as after power-on at `now`, keeping what is not volatile: the
    /// calibration, the fault memory and the diagnostic identity and delay.
    fn restart(&mut self, now: Timestamp) {
        let cal = self.strategy.calibration().clone();
        let mut fresh = Tcu::new(cal);
        let aging = self.dtc.aging_cycles();
        fresh.dtc = std::mem::replace(&mut self.dtc, DtcMemory::new(aging));
        // The monitors start over: a new operation cycle for the DTCs.
        fresh.dtc.new_operation_cycle();
        fresh.diag = self.diag.restarted();
        // A reset ends an adjustment (0x2F), but its clutch is handed back as ever.
        fresh.io_hand_back = std::array::from_fn(|k| self.io_hand_back[k] || self.io_last[k]);
        fresh.timers = TimerTable::all_at(now);
        // The response that asked for it, and events not drained yet, still go out.
        fresh.tx = std::mem::take(&mut self.tx);
        fresh.events = std::mem::take(&mut self.events);
        *self = fresh;
    }

    /// A calibration value a tester wrote (0x2E) or a routine learned (0x31) goes to
    /// the strategy.
    fn take_calibration(&mut self) {
        // Only what changed since: every write and every learning run counts a
        // generation (this runs after each diagnostic frame and timer).
        if self.diag.generation() == self.calibration_taken {
            return;
        }
        self.calibration_taken = self.diag.generation();
        let w = self.diag.written();
        if let Some(k) = w.kiss_angle_rad {
            self.strategy.set_kiss_angle(k);
        }
        let ms = |v: Option<f64>| v.map(|ms| std::time::Duration::from_secs_f64(ms * 1e-3));
        self.strategy
            .set_phase_times(ms(w.torque_phase_ms), ms(w.inertia_phase_ms));
        self.strategy.set_learned_kiss(self.diag.learned_kiss());
    }

    fn send_control(&mut self, now: Timestamp) {
        for k in 0..2 {
            self.inputs.motor_age[k] = now.saturating_sub(self.act_rx[k]);
        }
        let mut clutch = self.strategy.step(now, &self.inputs).clutch;
        // A tester's adjustment (0x2F) takes its clutch once the plant reports that
        // clutch's shaft free of any gear (send_gear_cmd asks for neutral): the car
        // cannot move whatever the clutch does. Handed back, it opens first.
        let (io, hand_back) = self.io_control(now);
        // What a learning run found goes to the fills at once; a self-test's verdict
        // is its DTC's test result.
        self.take_calibration();
        if let Some(passed) = self.diag.take_self_test_verdict() {
            self.report(Dtc::ActuatorSelfTestFailed, now, !passed, || {
                "actuator self-test (UDS 0x31): an actuator missed its travel or current check"
                    .into()
            });
        }
        for k in 0..2 {
            if let Some(angle) = io[k] {
                clutch[k] = if self.inputs.engaged[k] == NEUTRAL {
                    ClutchCmd::Position(angle)
                } else {
                    ClutchCmd::Open
                };
            } else if hand_back[k] {
                clutch[k] = ClutchCmd::Open;
            }
        }
        for (since, c) in self.open_since.iter_mut().zip(clutch) {
            *since = match (c == ClutchCmd::Open, *since) {
                (true, Some(t)) => Some(t),
                (true, None) => Some(now),
                (false, _) => None,
            };
        }
        self.clutch_sent = clutch;
        let mut cmd = TcuClutchCmd::zeroed();
        for (k, c) in clutch.iter().enumerate() {
            let (mode, force, pos) = match *c {
                ClutchCmd::Open => (TcuClutchCmdTcuC1Mode::Open, 0.0, 0.0),
                ClutchCmd::Position(a) => (TcuClutchCmdTcuC1Mode::Position, 0.0, a),
                ClutchCmd::Force(f) => (TcuClutchCmdTcuC1Mode::Force, f, 0.0),
            };
            // Both clutches' mode signals share one value table in the DBC.
            let mode = u8::from(mode);
            let open = u8::from(TcuClutchCmdTcuC1Mode::Open);
            // The strategy's values are already clamped to the DBC ranges; saturating
            // keeps an out-of-range calibration from turning into a missing frame.
            let ok = if k == 0 {
                cmd.set_tcu_c1_mode_raw_val(mode);
                cmd.set_tcu_c1_force_target_saturating(force).is_ok()
                    && cmd.set_tcu_c1_position_target_saturating(pos).is_ok()
            } else {
                cmd.set_tcu_c2_mode_raw_val(mode);
                cmd.set_tcu_c2_force_target_saturating(force).is_ok()
                    && cmd.set_tcu_c2_position_target_saturating(pos).is_ok()
            };
            if !ok {
                self.events.push(
                    now,
                    EventKind::EncodeFailed {
                        detail: format!(
                            "clutch {} command {c:?} is not a number; sending Open",
                            k + 1
                        ),
                    },
                );
                if k == 0 {
                    cmd.set_tcu_c1_mode_raw_val(open);
                } else {
                    cmd.set_tcu_c2_mode_raw_val(open);
                }
            }
        }
        e2e::protect(&mut cmd, self.clutch_counter.next_value());
        self.send_cyclic(Frame::from_frame(&cmd));
    }

    fn send_status(&mut self, now: Timestamp) {
        let out = *self.strategy.outputs();
        let mut st = TcuStatus::zeroed();
        st.set_tcu_gear_actual_raw_val(out.gear_actual);
        st.set_tcu_gear_target_raw_val(out.gear_target);
        st.set_tcu_shift_phase_raw_val(out.phase.raw());
        st.set_tcu_fault_active_raw_val(u8::from(self.dtc.any_active()));
        st.set_tcu_shift_refused_raw_val(out.refused.raw());
        st.set_tcu_active_dtc_raw_val(self.dtc.active_code());
        // 400 Nm is the DBC's "no limit".
        let _ = st.set_tcu_engine_torque_limit_saturating(out.torque_limit_nm.unwrap_or(400.0));
        self.send_cyclic(Frame::from_frame(&st));
        self.report_shift_state(now, &st);
    }

    /// Events for what `TCU_Status` reports differently from the last frame: the shift
    /// state, and a new refusal. Names are the DBC's value tables.
    fn report_shift_state(&mut self, now: Timestamp, st: &TcuStatus) {
        let state = (
            st.tcu_gear_actual_raw_val(),
            st.tcu_gear_target_raw_val(),
            st.tcu_shift_phase_raw_val(),
        );
        if state != self.shift_state {
            self.shift_state = state;
            self.events.push(
                now,
                EventKind::PhaseChanged {
                    gear_actual: state.0,
                    gear_target: state.1,
                    phase: value_name(TcuStatus::RAW_ID, "TCU_ShiftPhase", state.2),
                },
            );
        }
        let refused = st.tcu_shift_refused_raw_val();
        if refused != self.refused {
            self.refused = refused;
            if refused != u8::from(TcuStatusTcuShiftRefused::None) {
                self.events.push(
                    now,
                    EventKind::ShiftRefused {
                        reason: value_name(TcuStatus::RAW_ID, "TCU_ShiftRefused", refused),
                    },
                );
            }
        }
    }

    fn send_diag(&mut self) {
        let sat = |v: u64| u16::try_from(v).unwrap_or(u16::MAX);
        let mut d = TcuDiag::zeroed();
        d.set_tcu_diag_e2e_dropped_raw_val(sat(self.rx.e2e_dropped));
        d.set_tcu_diag_malformed_raw_val(sat(self.rx.malformed));
        d.set_tcu_diag_unknown_raw_val(sat(self.rx.ignored));
        let losses: u64 = self.monitors.iter().map(|m| m.losses()).sum();
        d.set_tcu_diag_timeouts_raw_val(u8::try_from(losses).unwrap_or(u8::MAX));
        d.set_tcu_diag_dtc_stored_raw_val(
            u8::try_from(self.dtc.records().iter().filter(|r| r.stored()).count())
                .unwrap_or(u8::MAX),
        );
        self.send_cyclic(Frame::from_frame(&d));
    }

    fn send_gear_cmd(&mut self, now: Timestamp) {
        let mut preselect = self.strategy.outputs().preselect;
        // A shaft whose clutch a tester controls (0x2F), or which is being handed
        // back, stays in neutral.
        let (io, hand_back) = self.io_control(now);
        for k in 0..2 {
            if io[k].is_some() || hand_back[k] {
                preselect[k] = NEUTRAL;
            }
        }
        let mut g = TcuGearCmd::zeroed();
        g.set_tcu_odd_gear_target_raw_val(preselect[0]);
        g.set_tcu_even_gear_target_raw_val(preselect[1]);
        self.gears.sent(now, preselect);
        e2e::protect(&mut g, self.gear_counter.next_value());
        self.send_cyclic(Frame::from_frame(&g));
    }
}

/// The DBC's name of a raw value of a signal with a value table ("?" for a value the
/// table does not list).
/// The lever position a `DRV_Selector` value stands for.
fn selector_of(lever: DrvInputsDrvSelector) -> Selector {
    match lever {
        DrvInputsDrvSelector::P => Selector::P,
        DrvInputsDrvSelector::R => Selector::R,
        DrvInputsDrvSelector::N => Selector::N,
        DrvInputsDrvSelector::D => Selector::D,
        DrvInputsDrvSelector::M => Selector::M,
        // A lever position that is not available (SNA: the lever's sensor failed) is
        // treated as N, no drive and both clutches open, until a valid position arrives.
        // (Values outside the table never get here.)
        DrvInputsDrvSelector::Sna | DrvInputsDrvSelector::_Other(_) => Selector::N,
    }
}

fn value_name(message_id: u16, signal: &str, raw: u8) -> &'static str {
    MessageSpec::by_id(message_id)
        .and_then(|m| m.signal(signal))
        .and_then(|s| s.choice_name(i64::from(raw)))
        .unwrap_or("?")
}

impl Default for Tcu {
    fn default() -> Self {
        Tcu::new(Calibration::default())
    }
}

/// Diagnostics over an ISO-TP outside the core, such as the Linux kernel's on
/// SocketCAN: the binary carries whole physically addressed messages both ways, and
/// the core's own ISO-TP stays out of the way. Functional requests (single frames by
/// ISO 15765-2) still come as raw frames; every response goes out here.
impl Tcu {
    /// Switches to an outside ISO-TP, for good (also across ECU resets).
    pub fn use_outside_isotp(&mut self) {
        self.diag.use_outside_isotp();
    }

    /// A physically addressed request as the outside ISO-TP received it.
    pub fn handle_diag_message(&mut self, now: Timestamp, req: &[u8]) {
        if self.rebooting_until.is_some() || !self.diag.outside_isotp() {
            return;
        }
        let (diag, mut live, _) = self.live();
        diag.handle_message(now, req, &mut live);
        self.take_calibration();
        self.reset_if_asked(now);
        self.report_ended(now);
        self.test_links(now);
    }

    /// The next response for the outside ISO-TP to send, oldest first.
    pub fn poll_diag_message(&mut self) -> Option<Vec<u8>> {
        self.diag.poll_message()
    }
}

impl Node for Tcu {
    fn handle_frame(&mut self, now: Timestamp, frame: &Frame) {
        self.rx.frames += 1;
        if self.rebooting_until.is_some() {
            self.rx.ignored += 1;
            return;
        }
        // The outside ISO-TP's own response frames, heard back on the raw socket.
        if self.diag.outside_isotp() && frame.standard_id() == Some(DiagTcuPhysResp::RAW_ID) {
            self.rx.ignored += 1;
            return;
        }
        if let Some(id) = frame.standard_id().filter(|id| Diagnostics::takes(*id)) {
            let (diag, mut live, tx) = self.live();
            diag.handle_frame(now, id, embedded_can::Frame::data(frame), &mut live, tx);
            self.take_calibration();
            self.reset_if_asked(now);
            self.report_ended(now);
            // After a clear or ControlDTCSetting back on, the DTCs follow the
            // monitors at once.
            self.test_links(now);
            return;
        }
        match receive(frame) {
            Ok(m) => self.read(now, m),
            Err(why) => self.rx.count_rejected(why),
        }
    }

    fn handle_timeout(&mut self, now: Timestamp) {
        match self.rebooting_until {
            Some(t) if now < t => return,
            Some(_) => self.restart(now),
            None => {}
        }
        self.supervise(now);
        let (diag, mut live, tx) = self.live();
        diag.handle_timeout(now, &mut live, tx);
        self.take_calibration();
        self.reset_if_asked(now);
        self.report_ended(now);
        self.test_links(now);
        if self.rebooting_until.is_some() {
            return;
        }
        // One control step per TcuClutchCmd cycle; status and gear command at their own.
        for timer in Tx::ALL {
            if !self.timers.is_due(*timer, now) {
                continue;
            }
            let cycle = match timer {
                Tx::Control => {
                    self.send_control(now);
                    TcuClutchCmd::CYCLE
                }
                Tx::Status => {
                    self.send_status(now);
                    TcuStatus::CYCLE
                }
                Tx::Diag => {
                    self.send_diag();
                    TcuDiag::CYCLE
                }
                Tx::GearCmd => {
                    self.send_gear_cmd(now);
                    TcuGearCmd::CYCLE
                }
            };
            self.timers.advance_past(*timer, now, cycle);
        }
        // A routine that ended in this control step answers its pending start now.
        if self.diag.server().response_pending() {
            let (diag, mut live, tx) = self.live();
            diag.pump(now, &mut live, tx);
        }
    }

    fn poll_transmit(&mut self) -> Option<Frame> {
        self.tx.pop_front()
    }

    fn poll_timeout(&self) -> Option<Timestamp> {
        if let Some(t) = self.rebooting_until {
            return Some(t);
        }
        // The schedule, and the supervision deadlines: a loss is acted on at the
        // instant it happens, not at the next cycle.
        let deadlines = self.monitors.iter().filter_map(|m| m.deadline());
        let diag = self.diag.poll_timeout();
        deadlines.chain(self.timers.next()).chain(diag).min()
    }

    fn poll_event(&mut self) -> Option<Event> {
        self.events.pop()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn drv(selector: u8, throttle: f64) -> Frame {
        let mut m = DrvInputs::zeroed();
        m.set_drv_selector_raw_val(selector);
        m.set_drv_throttle_pedal_nearest(throttle).unwrap();
        e2e::protect(&mut m, 0);
        Frame::from_frame(&m)
    }

    fn sent(tcu: &mut Tcu) -> Vec<Messages> {
        std::iter::from_fn(|| tcu.poll_transmit())
            .map(|f| decode(embedded_can::Frame::id(&f), embedded_can::Frame::data(&f)).unwrap())
            .collect()
    }

    #[test]
    fn sends_its_frames_at_their_dbc_cycle_times() {
        let mut tcu = Tcu::default();
        let mut counts = std::collections::HashMap::new();
        let mut t = Duration::ZERO;
        while t < Duration::from_millis(1000) {
            tcu.handle_timeout(t);
            for m in sent(&mut tcu) {
                *counts.entry(m.spec().name).or_insert(0) += 1;
            }
            t = tcu.poll_timeout().unwrap();
        }
        assert_eq!(counts["TCU_ClutchCmd"], 100);
        assert_eq!(counts["TCU_Status"], 100);
        assert_eq!(counts["TCU_GearCmd"], 50);
    }

    #[test]
    fn clutch_commands_are_e2e_protected_with_a_running_counter() {
        let mut tcu = Tcu::default();
        let mut counters = vec![];
        for i in 0..20u64 {
            tcu.handle_timeout(Duration::from_millis(10 * i));
            for m in sent(&mut tcu) {
                if let Messages::TcuClutchCmd(c) = m {
                    assert!(e2e::verify(&c));
                    counters.push(c.tcu_clutch_cmd_alive_counter());
                }
            }
        }
        assert_eq!(
            &counters[..17],
            &[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 0, 1]
        );
    }

    #[test]
    fn both_clutches_open_in_p_and_n_and_before_the_plant_is_heard() {
        for selector in [0u8, 2, 3] {
            let mut tcu = Tcu::default();
            tcu.handle_frame(Duration::ZERO, &drv(selector, 50.0));
            tcu.handle_timeout(Duration::ZERO);
            let cmd = sent(&mut tcu)
                .into_iter()
                .find_map(|m| {
                    if let Messages::TcuClutchCmd(c) = m {
                        Some(c)
                    } else {
                        None
                    }
                })
                .unwrap();
            assert_eq!(
                (cmd.tcu_c1_mode_raw_val(), cmd.tcu_c2_mode_raw_val()),
                (0, 0),
                "selector {selector}"
            );
        }
    }

    /// Feeds the TCU plant status frames every 10 ms (and DRV_Inputs in D with
    /// throttle) until `until`, unless silenced, returning the clutch commands sent.
    struct Rig {
        tcu: Tcu,
        now: Duration,
        last_plant: Duration,
        drv: e2e::AliveCounter,
        /// Raw `DRV_Selector` of the driver's frames (D unless a test changes it).
        selector: u8,
        /// ENG_Status, DCT_Status, ACT1_Status, ACT2_Status.
        plant: [e2e::AliveCounter; 4],
        /// The engaged gears the plant reports (odd, even).
        engaged: [u8; 2],
        /// The vehicle speed it reports [km/h].
        speed_kmh: f64,
        /// Added to the odd shaft's speed it reports [rpm] (0: what a gearbox has).
        odd_rpm_error: f64,
        /// Clutch 1's actuator: motor angle [rad] and clamp force [N] it reports.
        act1: (f64, f64),
    }

    impl Rig {
        fn new() -> Self {
            Rig {
                tcu: Tcu::default(),
                now: Duration::ZERO,
                last_plant: Duration::ZERO,
                drv: Default::default(),
                selector: 3,
                plant: Default::default(),
                engaged: [1, 2],
                speed_kmh: 0.0,
                odd_rpm_error: 0.0,
                act1: (0.0, 0.0),
            }
        }

        fn run(
            &mut self,
            until: Duration,
            plant: bool,
            driver: bool,
        ) -> Vec<(Duration, TcuClutchCmd)> {
            let mut out = vec![];
            let mut next_feed = self.now;
            while self.now <= until {
                let t = self.tcu.poll_timeout().unwrap().min(next_feed);
                if t > until {
                    break;
                }
                self.now = t;
                if t >= next_feed {
                    if plant {
                        self.last_plant = t;
                        for f in self.plant_frames() {
                            self.tcu.handle_frame(t, &f);
                        }
                    }
                    if driver {
                        let mut m = DrvInputs::zeroed();
                        m.set_drv_selector_raw_val(self.selector);
                        m.set_drv_throttle_pedal_nearest(30.0).unwrap();
                        e2e::protect(&mut m, self.drv.next_value());
                        self.tcu.handle_frame(t, &Frame::from_frame(&m));
                    }
                    next_feed = t + Duration::from_millis(10);
                }
                if self.tcu.poll_timeout().is_some_and(|d| d <= t) {
                    self.tcu.handle_timeout(t);
                }
                for m in sent(&mut self.tcu) {
                    if let Messages::TcuClutchCmd(c) = m {
                        out.push((t, c));
                    }
                }
            }
            out
        }
    }

    impl Rig {
        /// One protected frame of each plant status message the TCU reads.
        fn plant_frames(&mut self) -> [Frame; 4] {
            // Speeds as a gearbox has them (speed_check): the output's from the vehicle's,
            // an engaged shaft's from its gear's overall ratio.
            let cal = self.tcu.strategy().calibration();
            let output_rpm =
                self.speed_kmh / 3.6 / cal.tyre_radius_m * 60.0 / std::f64::consts::TAU;
            let shaft = |g: u8| cal.engine_rpm_in(g, output_rpm);
            let (odd_rpm, even_rpm) = (
                shaft(self.engaged[0]) + self.odd_rpm_error,
                shaft(self.engaged[1]),
            );
            let c = &mut self.plant;
            let mut d = DctStatus::zeroed();
            d.set_dct_odd_gear_engaged_raw_val(self.engaged[0]);
            d.set_dct_even_gear_engaged_raw_val(self.engaged[1]);
            d.set_dct_vehicle_speed_nearest(self.speed_kmh).unwrap();
            d.set_dct_output_speed_nearest(output_rpm).unwrap();
            d.set_dct_input_speed1_nearest(odd_rpm).unwrap();
            d.set_dct_input_speed2_nearest(even_rpm).unwrap();
            e2e::protect(&mut d, c[1].next_value());
            let mut e = EngStatus::zeroed();
            e.set_eng_speed_nearest(1500.0).unwrap();
            e2e::protect(&mut e, c[0].next_value());
            let mut a1 = Act1Status::zeroed();
            a1.set_act1_motor_angle_nearest(self.act1.0).unwrap();
            a1.set_act1_normal_force_nearest(self.act1.1).unwrap();
            e2e::protect(&mut a1, c[2].next_value());
            let mut a2 = Act2Status::zeroed();
            e2e::protect(&mut a2, c[3].next_value());
            [
                Frame::from_frame(&e),
                Frame::from_frame(&d),
                Frame::from_frame(&a1),
                Frame::from_frame(&a2),
            ]
        }
    }

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn losing_the_plant_opens_both_clutches_within_three_cycles_and_recovers() {
        let mut r = Rig::new();
        let before = r.run(500 * MS, true, true);
        assert_eq!(
            before.last().unwrap().1.tcu_c1_mode_raw_val(),
            2,
            "launching on clutch 1"
        );
        let last_plant_frame = r.last_plant;
        let during = r.run(1000 * MS, false, true);
        let first_open = during
            .iter()
            .find(|(_, c)| c.tcu_c1_mode_raw_val() == 0)
            .unwrap()
            .0;
        // At the timeout of 2.5 cycles exactly, inside the three cycles allowed.
        assert_eq!(first_open - last_plant_frame, 25 * MS);
        assert!(during
            .iter()
            .filter(|(t, _)| *t >= first_open)
            .all(|(_, c)| c.tcu_c1_mode_raw_val() == 0 && c.tcu_c2_mode_raw_val() == 0));
        assert!(r.tcu.dtcs().is_active(Dtc::PlantStatusLost));
        let after = r.run(1500 * MS, true, true);
        assert!(
            !r.tcu.dtcs().is_active(Dtc::PlantStatusLost),
            "healed after the plant is back"
        );
        assert_eq!(
            after.last().unwrap().1.tcu_c1_mode_raw_val(),
            2,
            "driving again"
        );
        let rec = r
            .tcu
            .dtcs()
            .records()
            .iter()
            .find(|d| d.code == 0xC100)
            .unwrap();
        assert_eq!((rec.stored(), rec.occurrences), (true, 1));
    }

    #[test]
    fn a_selector_not_available_is_taken_as_n() {
        // Driving off in D, then the lever's sensor fails (SNA) or the lever goes to N:
        // the TCU must do the same in both cases, ending with both clutches open once
        // the neutral release's ramp (end time + 1 s) is over.
        let run = |selector: u8| {
            let mut r = Rig::new();
            r.run(500 * MS, true, true);
            assert_eq!(r.tcu.inputs().selector, Selector::D);
            r.selector = selector;
            let cmds = r.run(2500 * MS, true, true);
            let last = cmds
                .last()
                .map(|(_, c)| (c.tcu_c1_mode_raw_val(), c.tcu_c2_mode_raw_val()));
            let raw: Vec<_> = cmds.iter().map(|(t, c)| (*t, *c.raw())).collect();
            (r.tcu.inputs().selector, r.tcu.rx_stats(), last, raw)
        };
        let (sel_n, rx_n, last_n, cmds_n) = run(u8::from(DrvInputsDrvSelector::N));
        let (sel_sna, rx_sna, last_sna, cmds_sna) = run(u8::from(DrvInputsDrvSelector::Sna));
        assert_eq!(sel_n, Selector::N);
        assert_eq!(sel_sna, Selector::N);
        assert_eq!(rx_sna, rx_n, "an SNA frame is a valid frame, no drop");
        assert_eq!(cmds_sna, cmds_n, "SNA gives N's clutch commands");
        assert_eq!(last_n, Some((0, 0)), "both clutches open");
        assert_eq!(last_sna, last_n);
    }

    #[test]
    fn a_selector_outside_the_table_is_not_acted_on() {
        // Raw 10 with a valid CRC and counter: what a flood frame carried.
        let mut r = Rig::new();
        r.run(500 * MS, true, true);
        let before = r.tcu.rx_stats();
        r.selector = 10;
        r.run(600 * MS, true, true);
        assert_eq!(
            r.tcu.inputs().selector,
            Selector::D,
            "the lever is still in D"
        );
        let after = r.tcu.rx_stats();
        // The rig feeds at 500, 510, .., 600 ms (it starts again where the last run ended).
        assert_eq!(
            after.malformed - before.malformed,
            11,
            "every such frame counted"
        );
        r.selector = u8::from(DrvInputsDrvSelector::N);
        r.run(700 * MS, true, true);
        assert_eq!(
            r.tcu.inputs().selector,
            Selector::N,
            "a valid position is acted on again"
        );
    }

    #[test]
    fn a_clamp_on_a_clutch_held_open_is_acted_on_at_its_second_frame_only() {
        // In N both clutches are commanded open.
        let mut r = Rig::new();
        r.selector = u8::from(DrvInputsDrvSelector::N);
        r.run(500 * MS, true, true);
        let _ = events(&mut r.tcu);
        let clamps = |r: &mut Rig| -> Vec<(Duration, f64)> {
            events(&mut r.tcu)
                .into_iter()
                .filter_map(|e| match e.kind {
                    EventKind::ClampUnconfirmed { force_n, .. } => Some((e.at, force_n)),
                    _ => None,
                })
                .collect()
        };
        // One frame clamping 3000 N at 12 rad (a force that angle allows), then open
        // again: never acted on, and reported at the frame that did not repeat it.
        r.act1 = (12.0, 3000.0);
        r.run(500 * MS, true, true);
        assert_eq!(
            r.tcu.inputs().normal_force_n[0],
            0.0,
            "a clamp in one frame"
        );
        r.act1 = (0.0, 0.0);
        r.run(510 * MS, true, true);
        // (A run feeds again at the instant the last one ended.)
        assert_eq!(clamps(&mut r), [(500 * MS, 3000.0)]);
        // Held (a runaway actuator): acted on at its second frame, not reported.
        r.act1 = (12.0, 3000.0);
        r.run(510 * MS, true, true);
        assert_eq!(r.tcu.inputs().normal_force_n[0], 0.0, "the first frame");
        r.run(520 * MS, true, true);
        assert_eq!(r.tcu.inputs().normal_force_n[0], 3000.0, "the second");
        r.run(600 * MS, true, true);
        assert_eq!(clamps(&mut r), []);
    }

    #[test]
    fn a_new_lever_position_is_acted_on_at_its_second_frame_only() {
        let mut r = Rig::new();
        r.run(500 * MS, true, true);
        let _ = events(&mut r.tcu);
        // One frame with N (a run feeds again at the instant the last one ended, and
        // at every 10 ms up to its end), then D again: not acted on at all, and reported.
        r.selector = u8::from(DrvInputsDrvSelector::N);
        r.run(500 * MS, true, true);
        assert_eq!(r.tcu.inputs().selector, Selector::D, "N in one frame");
        r.selector = u8::from(DrvInputsDrvSelector::D);
        r.run(510 * MS, true, true);
        assert_eq!(r.tcu.inputs().selector, Selector::D);
        let unconfirmed: Vec<_> = events(&mut r.tcu)
            .into_iter()
            .filter_map(|e| match e.kind {
                EventKind::LeverUnconfirmed { position } => Some((e.at, position)),
                _ => None,
            })
            .collect();
        assert_eq!(unconfirmed, [(500 * MS, "N")]);
        // N held: acted on at its second frame, 10 ms after the first.
        r.selector = u8::from(DrvInputsDrvSelector::N);
        r.run(510 * MS, true, true);
        assert_eq!(r.tcu.inputs().selector, Selector::D, "the first frame of N");
        r.run(520 * MS, true, true);
        assert_eq!(r.tcu.inputs().selector, Selector::N, "the second");
        // One frame with R, then the driver's frames are lost: R was in one frame only.
        let _ = events(&mut r.tcu);
        r.selector = u8::from(DrvInputsDrvSelector::R);
        r.run(520 * MS, true, true);
        r.run(600 * MS, true, false);
        assert!(!r.tcu.inputs().driver_ok);
        assert_eq!(r.tcu.inputs().selector, Selector::N);
        let unconfirmed: Vec<_> = events(&mut r.tcu)
            .into_iter()
            .filter_map(|e| match e.kind {
                EventKind::LeverUnconfirmed { position } => Some(position),
                _ => None,
            })
            .collect();
        assert_eq!(unconfirmed, ["R"]);
        // After the loss the new position is confirmed afresh.
        r.selector = u8::from(DrvInputsDrvSelector::D);
        r.run(700 * MS, true, true);
        assert!(r.tcu.inputs().driver_ok);
        assert_eq!(r.tcu.inputs().selector, Selector::D, "D after the loss");
        assert!(
            !events(&mut r.tcu)
                .iter()
                .any(|e| matches!(e.kind, EventKind::LeverUnconfirmed { .. })),
            "a held position is no unconfirmed one"
        );
    }

    #[test]
    fn speeds_no_gearbox_has_are_not_acted_on_and_never_fitting_ones_are_a_loss() {
        let mut r = Rig::new();
        r.speed_kmh = 20.0;
        r.run(1000 * MS, true, true);
        let _ = events(&mut r.tcu);
        let taken = r.tcu.inputs().input_rpm;
        assert!(taken[0] > 900.0, "1st at 20 km/h: {taken:?}");
        // One frame with the odd shaft 500 rpm off 1st's speed: not acted on, reported.
        r.odd_rpm_error = 500.0;
        r.run(1000 * MS, true, true);
        assert_eq!(r.tcu.inputs().input_rpm, taken);
        let implausible: Vec<_> = events(&mut r.tcu)
            .into_iter()
            .filter_map(|e| match e.kind {
                EventKind::SpeedImplausible { message, detail } => Some((message, detail)),
                _ => None,
            })
            .collect();
        assert_eq!(implausible.len(), 1, "{implausible:?}");
        assert!(implausible[0].1.contains("odd shaft"), "{implausible:?}");
        // Never fitting (a TCU calibrated for another gearbox): the frames keep no link
        // alive, and the TCU goes to the loss's safe state after its timeout.
        r.run(1100 * MS, true, true);
        assert!(r.tcu.dtcs().is_active(Dtc::PlantStatusLost));
        assert!(!r.tcu.inputs().plant_ok);
        // Fitting again: back after the recovery frames.
        r.odd_rpm_error = 0.0;
        r.run(1200 * MS, true, true);
        assert!(r.tcu.inputs().plant_ok);
        assert!(!r.tcu.dtcs().is_active(Dtc::PlantStatusLost));
    }

    #[test]
    fn losing_the_driver_means_no_throttle_and_a_dtc() {
        let mut r = Rig::new();
        r.run(500 * MS, true, true);
        assert_eq!(r.tcu.inputs().throttle_pct, 30.0);
        r.run(600 * MS, true, false);
        assert_eq!(r.tcu.inputs().throttle_pct, 0.0);
        assert!(!r.tcu.inputs().driver_ok);
        assert!(r.tcu.dtcs().is_active(Dtc::DriverInputsLost));
        r.run(700 * MS, true, true);
        assert!(r.tcu.inputs().driver_ok && r.tcu.inputs().throttle_pct == 30.0);
        assert!(!r.tcu.dtcs().is_active(Dtc::DriverInputsLost));
    }

    fn events(tcu: &mut Tcu) -> Vec<Event> {
        std::iter::from_fn(|| tcu.poll_event()).collect()
    }

    #[test]
    fn a_lost_driver_is_an_event_at_the_timeout_instant_and_heals_after_initial_and_three_frames() {
        let mut r = Rig::new();
        r.run(500 * MS, true, true);
        let start = events(&mut r.tcu);
        let established: Vec<_> = start
            .iter()
            .filter_map(|e| match e.kind {
                EventKind::LinkEstablished { message } => Some(message),
                _ => None,
            })
            .collect();
        assert_eq!(established.len(), 5, "{start:?}");
        assert!(established.contains(&"DRV_Inputs"));
        r.run(600 * MS, true, false);
        let lost = events(&mut r.tcu);
        // The last driver frame came at 500 ms; 2.5 cycles of 10 ms later it is lost.
        let loss = lost
            .iter()
            .find(|e| {
                matches!(
                    e.kind,
                    EventKind::LossDetected {
                        message: "DRV_Inputs",
                        ..
                    }
                )
            })
            .expect("a LossDetected event");
        assert_eq!(loss.at, 525 * MS);
        let dtc = lost
            .iter()
            .find_map(|e| match &e.kind {
                EventKind::DtcRaised {
                    code, occurrences, ..
                } => Some((e.at, *code, *occurrences)),
                _ => None,
            })
            .expect("a DtcRaised event");
        assert_eq!(dtc, (525 * MS, 0xC140, 1));
        r.run(700 * MS, true, true);
        let back = events(&mut r.tcu);
        let healed: Vec<_> = back
            .iter()
            .filter(|e| {
                matches!(
                    e.kind,
                    EventKind::LossHealed {
                        message: "DRV_Inputs",
                        ..
                    } | EventKind::DtcHealed { code: 0xC140 }
                )
            })
            .map(|e| e.at)
            .collect();
        // Frames again from 600 ms: the loss reset E2E, so 600 ms is the INITIAL frame
        // and the third frame acted on (630 ms) ends the loss.
        assert_eq!(healed, [630 * MS, 630 * MS], "{back:?}");
    }

    #[test]
    fn a_driver_frame_with_a_bad_crc_is_an_e2e_drop_event() {
        let mut r = Rig::new();
        r.run(100 * MS, true, true);
        events(&mut r.tcu);
        let mut m = DrvInputs::zeroed();
        e2e::protect(&mut m, 5);
        m.set_drv_inputs_checksum_raw_val(m.drv_inputs_checksum_raw_val() ^ 0x55);
        r.tcu.handle_frame(r.now, &Frame::from_frame(&m));
        let ev = events(&mut r.tcu);
        assert_eq!(
            ev.iter().map(|e| &e.kind).collect::<Vec<_>>(),
            [&EventKind::E2eDropped {
                message: "DRV_Inputs",
                verdict: "WRONGCRC"
            }]
        );
    }

    #[test]
    fn driver_frames_with_a_bad_crc_are_dropped_and_counted() {
        let mut r = Rig::new();
        r.run(100 * MS, true, true);
        let mut m = DrvInputs::zeroed();
        m.set_drv_selector_raw_val(3);
        m.set_drv_throttle_pedal_nearest(99.0).unwrap();
        e2e::protect(&mut m, 5);
        m.set_drv_inputs_checksum_raw_val(m.drv_inputs_checksum_raw_val() ^ 0x55);
        r.tcu.handle_frame(r.now, &Frame::from_frame(&m));
        assert_eq!(r.tcu.rx_stats().e2e_dropped, 1);
        assert_eq!(
            r.tcu.inputs().throttle_pct,
            30.0,
            "the bad frame's 99 % is not used"
        );
    }

    #[test]
    fn a_forged_counter_jump_costs_the_forged_frame_only() {
        let mut r = Rig::new();
        r.run(100 * MS, true, true);
        let mut peek = r.drv;
        let next = peek.next_value();
        let mut m = DrvInputs::zeroed();
        m.set_drv_selector_raw_val(3);
        m.set_drv_throttle_pedal_nearest(99.0).unwrap();
        e2e::protect(&mut m, next + 5); // protect wraps it mod 15
        r.tcu.handle_frame(r.now, &Frame::from_frame(&m));
        assert_eq!(
            r.tcu.inputs().throttle_pct,
            30.0,
            "the forged 99 % is not used"
        );
        let before = r.tcu.driver_e2e().acted;
        r.run(200 * MS, true, true);
        let c = r.tcu.driver_e2e();
        // The genuine frames after it (at 100, 110, .., 200 ms): all eleven acted on.
        assert_eq!((c.wrong_sequence, c.acted - before), (1, 11));
        assert_eq!(r.tcu.rx_stats().e2e_dropped, 1);
    }

    /// `f` with its CRC (byte 0) wrong.
    fn bad_crc(f: &Frame) -> Frame {
        let mut d = embedded_can::Frame::data(f).to_vec();
        d[0] ^= 0x5A;
        <Frame as embedded_can::Frame>::new(embedded_can::Frame::id(f), &d).unwrap()
    }

    #[test]
    fn plant_status_frames_with_a_bad_crc_or_a_counter_jump_are_dropped_and_counted() {
        let mut r = Rig::new();
        r.run(300 * MS, true, true);
        let before = r.tcu.plant_e2e();
        let engaged = r.tcu.inputs().engaged;
        // Forged frames of every plant message the TCU reads, saying something else:
        // other gears, another engine speed.
        let (genuine, counters) = (r.engaged, r.plant);
        r.engaged = [5, 6];
        let mut forged = r.plant_frames();
        // The forged frames carry the counters the genuine ones will: only the CRC is wrong.
        (r.engaged, r.plant) = (genuine, counters);
        for f in &forged {
            r.tcu.handle_frame(r.now, &bad_crc(f));
        }
        // The same frames with a valid CRC but a counter 7 ahead (WRONGSEQUENCE).
        let mut jump = DctStatus::zeroed();
        jump.set_dct_odd_gear_engaged_raw_val(5);
        let mut peek = r.plant[1];
        e2e::protect(&mut jump, peek.next_value() + 7);
        forged[1] = Frame::from_frame(&jump);
        r.tcu.handle_frame(r.now, &forged[1]);
        assert_eq!(r.tcu.rx_stats().e2e_dropped, 5);
        assert_eq!(r.tcu.inputs().engaged, engaged, "forged gears not taken");
        assert_eq!(r.tcu.inputs().engine_rpm, 1500.0);
        let after = r.tcu.plant_e2e();
        assert_eq!(before.map(|c| c.wrong_crc), [0; 4]);
        assert_eq!(after.map(|c| c.wrong_crc), [1; 4]);
        assert_eq!(after[1].wrong_sequence, 1);
        // The genuine frames after them (every 10 ms from 300 to 400 ms: the rig's next
        // run starts with a frame at the instant the last one ended) are all acted on.
        r.run(400 * MS, true, true);
        let end = r.tcu.plant_e2e();
        for k in 0..4 {
            assert_eq!(end[k].acted - after[k].acted, 11, "message {k}");
        }
        assert_eq!(r.tcu.rx_stats().e2e_dropped, 5);
        assert!(!r.tcu.dtcs().any_active());
    }

    #[test]
    fn plant_frames_that_fail_e2e_do_not_keep_the_plant_alive() {
        let mut r = Rig::new();
        r.run(300 * MS, true, true);
        let last = r.last_plant;
        // From now on only frames with a wrong CRC arrive, on time.
        let mut t = last;
        while t < last + 100 * MS {
            t += 10 * MS;
            for f in r.plant_frames() {
                r.tcu.handle_frame(t, &bad_crc(&f));
            }
            while r.tcu.poll_timeout().is_some_and(|d| d <= t) {
                let d = r.tcu.poll_timeout().unwrap();
                r.tcu.handle_timeout(d);
            }
        }
        assert!(r.tcu.dtcs().is_active(Dtc::PlantStatusLost));
        assert!(!r.tcu.inputs().plant_ok);
    }

    /// The TCU's (actual, target) gears.
    fn gears(tcu: &Tcu) -> (u8, u8) {
        let o = tcu.strategy().outputs();
        (o.gear_actual, o.gear_target)
    }

    #[test]
    fn a_reported_gear_the_tcu_never_commanded_is_a_dtc_not_the_truth() {
        let mut r = Rig::new();
        r.run(1000 * MS, true, true);
        assert_eq!(gears(&r.tcu), (1, 1), "launched in 1st");
        assert_eq!(r.tcu.inputs().engaged, [1, 2]);
        events(&mut r.tcu);
        // The plant claims 5th and reverse, which the TCU never preselected, and a
        // speed (the shafts' speeds to match): none of such a frame is taken (its speeds
        // would drive the schedule).
        r.engaged = [5, 7];
        r.speed_kmh = 30.0;
        r.run(1200 * MS, true, true);
        assert_eq!(
            r.tcu.inputs().vehicle_kmh,
            0.0,
            "the frame's speed is not taken"
        );
        assert!(r.tcu.dtcs().is_active(Dtc::GearImplausible));
        assert_eq!(r.tcu.dtcs().active_code(), 0xC402);
        assert_eq!(r.tcu.inputs().engaged, [1, 2], "the TCU keeps its gears");
        assert_eq!(gears(&r.tcu), (1, 1));
        let raised: Vec<_> = events(&mut r.tcu)
            .into_iter()
            .filter_map(|e| match e.kind {
                EventKind::DtcRaised { code, detail, .. } => Some((e.at, code, detail)),
                _ => None,
            })
            .collect();
        assert_eq!(raised.len(), 1, "{raised:?}");
        // At the first report of them (the rig's next run starts with a frame).
        assert_eq!((raised[0].0, raised[0].1), (1000 * MS, 0xC402));
        assert!(
            raised[0].2.contains("odd shaft reports gear 5"),
            "{}",
            raised[0].2
        );
        // Back to what was commanded: healed, still in 1st, the speed taken again.
        r.engaged = [1, 2];
        r.speed_kmh = 10.0;
        r.run(1300 * MS, true, true);
        assert_eq!(r.tcu.inputs().vehicle_kmh, 10.0);
        assert!(!r.tcu.dtcs().is_active(Dtc::GearImplausible));
        assert_eq!(gears(&r.tcu), (1, 1));
    }

    #[test]
    fn neutral_while_a_synchroniser_moves_is_no_dtc() {
        let mut r = Rig::new();
        r.run(1000 * MS, true, true);
        // The even shaft drops out of 2nd (a synchroniser leaving its gear).
        r.engaged = [1, 0];
        r.run(1100 * MS, true, true);
        assert!(!r.tcu.dtcs().any_active());
        assert_eq!(r.tcu.inputs().engaged, [1, 0]);
    }

    #[test]
    fn bad_frames_are_counted_not_fatal() {
        let mut tcu = Tcu::default();
        tcu.handle_frame(Duration::ZERO, &Frame::standard(0x7ff, &[1, 2]).unwrap());
        tcu.handle_frame(
            Duration::ZERO,
            &Frame::standard(DrvInputs::RAW_ID, &[1, 2, 3]).unwrap(),
        );
        let remote = <Frame as embedded_can::Frame>::new_remote(DrvInputs::MESSAGE_ID, 8).unwrap();
        tcu.handle_frame(Duration::ZERO, &remote);
        assert_eq!(
            tcu.rx_stats(),
            RxStats {
                frames: 3,
                ignored: 1,
                malformed: 2,
                e2e_dropped: 0
            }
        );
    }
}
