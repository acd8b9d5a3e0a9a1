"""Fault campaign on a real vcan0 (issue 6, "Faults on vcan0").

tests/faults_vcan.sh runs plant, tcu, the python-can driver (D, steady throttle) and
candump on vcan0 (inside a throwaway VM when this kernel has no CAN: tools/with-vcan0)
and, one after the other: kill -9 of the plant and its restart, kill -9 of the TCU and
its restart, vcan0 down for 2 s and up, a 10 s flood from cangen -g 0, DRV_Inputs
frames with a wrong CRC, a repeated counter and a counter jump injected by
tools/dct_tools/inject.py, and forged DCT_Status frames (wrong CRC, counter jump, each
claiming gears the TCU never commanded) injected the same way. This module decodes the candump log with cantools from
dbc/dct.dbc, aligns it with the campaign's events (OUT/events.txt, the same
gettimeofday clock as candump's timestamps), checks every expected reaction with its
measured time, and writes the table of the README's reliability section to
OUT/reliability.md (OUT: $DCT_FAULTS_OUT, default out/faults).
"""
from __future__ import annotations

import os
import re
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

import pytest

import reliability_bounds
import stall_evidence
from dct_tools import analysis, candump, e2e, load_db
from dct_tools import events as node_events

REPO = Path(__file__).resolve().parents[1]
OUT = Path(os.environ.get("DCT_FAULTS_OUT", REPO / "out" / "faults"))
# Runs of the whole campaign: a second one only when the only failures are gaps in the
# flood's message periods, each overlapped by a stall the probe saw that lasted the gap
# less one cycle (the emulated VM pauses now and then for 30-50 ms).
ATTEMPTS = 2

# Everything about the frames comes from dbc/dct.dbc: the messages on the bus in real time
# are the cyclic ones (the lockstep SIM_* frames are absent), who sends and who reads
# them, their IDs, lengths and cycle times, and the value tables.
DB = load_db()
CYCLIC = [m for m in DB.messages if m.cycle_time]
ID = {m.name: m.frame_id for m in CYCLIC}
LENGTH = {m.frame_id: m.length for m in CYCLIC}
CYCLE_MS = {m.name: m.cycle_time for m in CYCLIC}
TCU_TX = {m.name for m in CYCLIC if "TCU" in m.senders}
PLANT_TX = {m.name for m in CYCLIC if "PLANT" in m.senders}
TCU_READS = {m.name for m in CYCLIC if "TCU" in m.receivers}
DRV = DB.get_message_by_name("DRV_Inputs")
# The protected messages the TCU reads, each checked by its own E2E receiver.
CHECKED = {m.frame_id: m.name for m in CYCLIC if m.name in TCU_READS and e2e.is_protected(m)}
assert all(LENGTH[i] == 8 for i in CHECKED)


def _choice(msg: str, signal: str, name: str) -> int:
    return int(DB.get_message_by_name(msg).get_signal_by_name(signal).choice_to_number(name))


DTC_PLANT_LOST = _choice("TCU_Status", "TCU_ActiveDtc", "PlantStatusLost")
DTC_DRIVER_LOST = _choice("TCU_Status", "TCU_ActiveDtc", "DriverInputsLost")
DTC_GEAR = _choice("TCU_Status", "TCU_ActiveDtc", "GearImplausible")
# The TCU stores each code once (with its occurrence count): never more DTCs than the
# DBC's value table of TCU_ActiveDtc names, "None" aside.
N_DTC_CODES = sum(1 for v in DB.get_message_by_name("TCU_Status").get_signal_by_name("TCU_ActiveDtc").choices if v != 0)
STATUS = DB.get_message_by_name("DCT_Status")
# What the forged DCT_Status frames claim (tests/faults_vcan.sh passes these to inject.py).
FORGED_GEARS = (_choice("DCT_Status", "DCT_OddGearEngaged", "Gear1"), _choice("DCT_Status", "DCT_EvenGearEngaged", "Reverse"))
OPEN, FORCE = (_choice("TCU_ClutchCmd", "TCU_C1_Mode", n) for n in ("Open", "Force"))
assert (OPEN, FORCE) == tuple(_choice("TCU_ClutchCmd", "TCU_C2_Mode", n) for n in ("Open", "Force"))
# Injected frames per kind (tests/faults_vcan.sh passes these to inject.py).
N_INJECT = 50
# The TCU stamps a frame when it processes it, not with its arrival on the bus: a TCU woken
# a few ms late sees a gap longer than the log's.
TCU_LATE_S = 0.006
# The plant's status messages the TCU supervises.
PLANT_STATUS = ("ENG_Status", "DCT_Status", "ACT1_Status", "ACT2_Status")


# ----------------------------------------------------------------- the log
@dataclass
class Msg:
    t: float
    name: str
    data: bytes
    sig: dict


@dataclass
class Campaign:
    out: Path
    frames: list
    stats: candump.ParseStats
    events: list[tuple[float, str, dict]]
    msgs: dict[str, list[Msg]]
    inject: list[tuple[float, str, str]]
    inject_status: list[tuple[float, str, str]]
    alive: dict[str, int]
    drops_reported: int
    # What the TCU reported (OUT/tcu.events): the instants it detected losses.
    tcu_events: list = field(default_factory=list)
    results: dict = field(default_factory=dict)

    def ev(self, name: str, nth: int = 0) -> float:
        hits = [t for t, n, _ in self.events if n == name]
        assert len(hits) > nth, f"event {name} #{nth} missing from events.txt"
        return hits[nth]

    def raw(self, msg, t_from: float, t_to: float = float("inf")) -> list[Msg]:
        """Every frame on ``msg``'s ID with its DBC length, valid or not (what a receiver
        sees), t_from <= t < t_to; signals not decoded."""
        return [Msg(f.timestamp, msg.name, bytes(f.data), {}) for f in self.frames
                if f.arbitration_id == msg.frame_id and f.is_extended == msg.is_extended_frame
                and len(f.data) == msg.length and t_from <= f.timestamp < t_to]

    def tcu_loss_times(self, message: str) -> list[float]:
        """Instants (gettimeofday, the candump clock) at which the TCU detected the loss
        of ``message``: its LossDetected events (OUT/tcu.events, both TCU runs)."""
        return sorted(e["wall"] for e in node_events.select(self.tcu_events, "LossDetected", message=message))

    def silences(self, t0: float, t1: float, over: float) -> list[tuple[float, float]]:
        """Bus-wide silences (no frame from anyone) longer than ``over`` s: VM stalls."""
        ts = [f.timestamp for f in self.frames if t0 <= f.timestamp < t1]
        return [(a, b - a) for a, b in zip(ts, ts[1:]) if b - a > over]

    def ev_fields(self, name: str) -> dict:
        return next(f for _, n, f in self.events if n == name)

    def between(self, name: str, t0: float, t1: float) -> list[Msg]:
        return [m for m in self.msgs[name] if t0 <= m.t < t1]

    def first(self, name: str, t0: float, pred=lambda m: True, t1: float = float("inf")) -> Msg | None:
        return next((m for m in self.msgs[name] if t0 < m.t < t1 and pred(m)), None)

    def last(self, names, t0: float, t1: float) -> Msg | None:
        cands = [m for n in names for m in self.msgs[n] if t0 <= m.t < t1]
        return max(cands, key=lambda m: m.t) if cands else None


def genuine(db, name: str, data: bytes) -> bool:
    """A frame our nodes could have sent: DBC length, and valid E2E where protected.

    During the flood cangen also sends random frames on our IDs; those with a random
    length (8 in 9 of them) or a wrong CRC are not taken for the nodes' frames."""
    msg = db.get_message_by_name(name)
    if len(data) != msg.length:
        return False
    if e2e.is_protected(msg):
        return e2e.check(db, name, data)
    # Unprotected: the bits no signal uses are zero in our nodes' frames (a random
    # frame passes with probability 2^-unused; the Diag messages use all 64 bits and
    # cannot be told apart this way).
    return int.from_bytes(data, "little") & ~_used_mask(msg) == 0


_MASKS: dict[str, int] = {}

# The Diag messages use (almost) every bit, so a random flood frame on their ID has the
# right length and no unused bit set 1 time in 9 (or 9 * 128). Their counters only grow
# while the sender lives (saturating), the DTC count stays tiny and timeouts come a few
# at a time; a random frame still fits one step of that now and then (once in a 10 s
# flood, 2026-12-25), so the sender's frames are the longest sequence that fits (diag_chain).
DIAG_COUNTERS = {
    "TCU_Diag": ("TCU_Diag_E2eDropped", "TCU_Diag_Malformed", "TCU_Diag_Unknown", "TCU_Diag_Timeouts"),
    "PLANT_Diag": ("PLANT_Diag_E2eDropped", "PLANT_Diag_Malformed", "PLANT_Diag_Unknown", "PLANT_Diag_Timeouts"),
}


def diag_step(name: str, a: Msg, b: Msg) -> bool:
    """Whether the sender of Diag frame ``a`` could send ``b`` next: its counters only grow and
    timeouts come a few at a time, or ``b`` is the first frame of a restarted sender (no frame
    of it for 0.3 s)."""
    if b.t - a.t > 0.3:
        return True
    keys = DIAG_COUNTERS[name]
    return all(b.sig[k] >= a.sig[k] for k in keys) and b.sig[keys[3]] - a.sig[keys[3]] <= 10


def diag_chain(name: str, cands: list[Msg]) -> list[Msg]:
    """The sender's frames among ``cands`` (the Diag frames with the DBC length and no unused
    bit set, in time order): the longest sequence diag_step allows. A flood frame that passes
    every check of one step (in a campaign run on 2026-12-25 one with larger counters did, and taking frames
    greedily then refused the TCU's next three, a 393 ms "gap") breaks the sequence of the
    sender's frames around it, so the longest one leaves it out."""
    if name == "TCU_Diag":
        cands = [m for m in cands if m.sig["TCU_Diag_DtcStored"] <= N_DTC_CODES]
    n = len(cands)
    best, back = [1] * n, [-1] * n
    # The best chain ending 0.3 s or more before frame i (a restart may follow it), and
    # the first frame within 0.3 s of i.
    far, p = -1, 0
    for i in range(n):
        ti = cands[i].t
        while p < i and cands[p].t < ti - 0.3:
            if far < 0 or best[p] > best[far]:
                far = p
            p += 1
        if far >= 0:
            best[i], back[i] = best[far] + 1, far
        for j in range(p, i):
            if best[j] + 1 > best[i] and diag_step(name, cands[j], cands[i]):
                best[i], back[i] = best[j] + 1, j
    if not n:
        return []
    i = max(range(n), key=lambda k: best[k])
    chain = []
    while i >= 0:
        chain.append(cands[i])
        i = back[i]
    return chain[::-1]


def _used_mask(msg) -> int:
    if msg.name not in _MASKS:
        mask = 0
        for s in msg.signals:
            assert s.byte_order == "little_endian"
            mask |= ((1 << s.length) - 1) << s.start
        _MASKS[msg.name] = mask
    return _MASKS[msg.name]


def load(out: Path) -> Campaign:
    db = DB
    frames, stats = candump.read_log(out / "bus.log", warn=None)
    drops = 0
    with open(out / "bus.log", errors="replace") as fh:
        for line in fh:
            if line.startswith("DROPCOUNT"):
                # "DROPCOUNT: dropped N CAN frame(s) on 'vcan0' socket (total drops M)"
                try:
                    drops = int(line.rsplit("total drops", 1)[1].strip(" )\n"))
                except (IndexError, ValueError):
                    pass
    by_id = {v: k for k, v in ID.items()}
    msgs: dict[str, list[Msg]] = {k: [] for k in ID}
    for f in frames:
        name = by_id.get(f.arbitration_id)
        if name is None or f.is_extended or not genuine(db, name, f.data):
            continue
        sig = db.decode_message(f.arbitration_id, f.data, decode_choices=False)
        msgs[name].append(Msg(f.timestamp, name, bytes(f.data), sig))
    for name in DIAG_COUNTERS:
        msgs[name] = diag_chain(name, msgs[name])
    events = []
    for line in (out / "events.txt").read_text().splitlines():
        parts = line.split()
        fields = dict(p.split("=", 1) for p in parts[3:] if "=" in p)
        events.append((float(parts[0]), parts[2], fields))
    def inject_log(path: Path) -> list[tuple[float, str, str]]:
        rows = []
        for line in path.read_text().splitlines():
            parts = line.split(maxsplit=2)
            if len(parts) >= 2:
                rows.append((float(parts[0]), parts[1], parts[2] if len(parts) > 2 else ""))
        return rows
    inject = inject_log(out / "inject.log")
    inject_status = inject_log(out / "inject_status.log")
    alive = {}
    for line in (out / "alive.txt").read_text().splitlines():
        k, v = line.split()
        alive[k] = int(v)
    tcu_events = node_events.read(out / "tcu.events")
    return Campaign(out, frames, stats, events, msgs, inject, inject_status, alive, drops, tcu_events)


def run_campaign(out: Path) -> None:
    binaries = [REPO / "target" / "release" / b for b in ("tcu", "plant")]
    missing = [str(b) for b in binaries if not b.exists()]
    assert not missing, f"build first (cargo build --release --bins): missing {missing}"
    out.mkdir(parents=True, exist_ok=True)
    run = subprocess.run(
        # The VM's own timeout first, so qemu is gone when this one gives up. The campaign
        # took 454 s in one CI run and 869 s on 2026-12-22 on a machine of the same kind
        # with its flood at 30 s (most of it), 356 s with the flood at 10 s: 1500 s leaves
        # room for the slow case.
        [str(REPO / "tools" / "with-vcan0"), "--timeout", "1500", "--", str(REPO / "tests" / "faults_vcan.sh"), str(out)],
        cwd=REPO, capture_output=True, text=True, timeout=1560,
    )
    print(run.stdout)
    print(run.stderr)
    assert run.returncode == 0, f"fault campaign failed ({run.returncode}): {run.stderr[-2000:]}"
    assert (out / "bus.log").stat().st_size > 0, "candump recorded nothing"


# ------------------------------------------------------------ the analysis
def gear_states(status: list[Msg]) -> list[tuple[int, int]]:
    """The TCU's (actual, target) gears in TCU_Status frames, without repeats."""
    out: list[tuple[int, int]] = []
    for m in status:
        g = (int(m.sig["TCU_GearActual"]), int(m.sig["TCU_GearTarget"]))
        if not out or out[-1] != g:
            out.append(g)
    return out


SHAFT_SIGNAL = {g: ("TCU_OddGearTarget" if g % 2 else "TCU_EvenGearTarget") for g in range(1, 7)}


def foreign_gear_changes(status: list[Msg], gear_cmds: list[Msg], losses: list[float]) -> tuple[list, list]:
    """The TCU's gear changes in ``status`` (TCU_Status, in order) that no shift of its own
    explains, and all changes, as (time, (actual, target) before, after).

    The TCU's own shift to gear b: the target becomes b one gear from the actual one
    (the schedule shifts one gear at a time), then the actual gear becomes b, and by then
    the TCU has preselected b on b's shaft (a TCU_GearCmd before the change). A change
    within 2 s after the TCU lost a plant status message is its own re-engagement (the
    plant back after a loss) and is not judged. A forged DCT_Status taken as the truth
    would show as an actual gear that was never the target (the old (3, 3) -> (1, 1))."""
    foreign, changes = [], []
    prev = None
    for m in status:
        g = (int(m.sig["TCU_GearActual"]), int(m.sig["TCU_GearTarget"]))
        if prev is not None and g != prev:
            changes.append((m.t, prev, g))
            after_loss = any(0 <= m.t - t <= 2.0 for t in losses)
            (pa, pt), (a, t) = prev, g
            ok = True
            if a != pa:
                cmd = next((x for x in reversed(gear_cmds) if x.t < m.t), None)
                preselected = a in SHAFT_SIGNAL and cmd is not None and int(cmd.sig[SHAFT_SIGNAL[a]]) == a
                ok = pt == a and preselected
            if t != a and t != pt:
                ok = ok and abs(t - a) == 1
            if not ok and not after_loss:
                foreign.append((m.t, prev, g))
        prev = g
    return foreign, changes


def modes(m: Msg) -> tuple[int, int]:
    return int(m.sig["TCU_C1_Mode"]), int(m.sig["TCU_C2_Mode"])


def periods(ms: list[Msg]) -> tuple[float, float, int]:
    """(median period ms, largest gap ms, frames), by the one period analysis (dct_tools.analysis)."""
    ps = analysis.period_stats([m.t for m in ms], min_frames=2)
    if ps.median is None:
        return float("nan"), float("nan"), ps.count
    return ps.median * 1e3, ps.max_gap * 1e3, ps.count


def simulate_receiver(drv: list[Msg], losses: list[float], count_from: float, count_to: float,
                      accepted: list | None = None, name: str = DRV.name) -> tuple[int, int]:
    """The TCU's profile 1 receiver (dct_dbc::e2e::Receiver: E2E_P01Check and E2E_SM) over the recorded
    DRV_Inputs sequence (every frame of the ID with the DBC length, valid or not), with
    the project's one Python receiver, dct_tools.e2e.Receiver.

    Like the TCU, the sequence is forgotten (resync) when DRV_Inputs times out; the
    instants come from the TCU's own log (``losses``: its "DRV_Inputs lost" lines, on
    the same gettimeofday clock), and the resync applies to the first frame after one.
    Returns (frames dropped with count_from < t <= count_to, resyncs in that span);
    the instants of the accepted frames are appended to ``accepted`` when given."""
    rx = e2e.Receiver(DB, name)
    dropped = resyncs = 0
    li = 0
    for m in drv:
        while li < len(losses) and losses[li] < m.t:
            li += 1
            rx.resync()
            if count_from < m.t <= count_to:
                resyncs += 1
        answer = rx.check(m.data)
        ok = answer == "OK"
        if ok and accepted is not None:
            accepted.append(m.t)
        # The INITIAL frame after a resync is not acted on, and not counted as a drop.
        if answer not in ("OK", "INITIAL") and count_from < m.t <= count_to:
            dropped += 1
    return dropped, resyncs


# Speed signals of the plant's status messages (and the engine's torque) and how far one
# frame's value may sit from the midpoint of its accepted neighbours' before it is an
# outlier (a ramp's frame sits on the midpoint; the free shafts' fastest genuine change is
# about 1200 rpm per frame, the engine's 99 rpm, over the scenario files; the torque's 117
# Nm, in a cut the TCU's limit makes, against the TCU's reach of 150 Nm).
SPEED_OUTLIER = {
    "DCT_Status": {"DCT_InputSpeed1": 300.0, "DCT_InputSpeed2": 300.0, "DCT_OutputSpeed": 20.0,
                   "DCT_VehicleSpeed": 5.0},
    "ENG_Status": {"ENG_Speed": 300.0, "ENG_Torque": 100.0},
}
# The TCU's reach for ENG_Torque between frames [Nm], as the DBC states it.
_reach = re.search(r"ENG_Torque more than (\d+) Nm", DB.get_message_by_name("ENG_Status").comment or "")
assert _reach, "the DBC states the TCU's torque check"
ENGINE_TORQUE_REACH_NM = float(_reach[1])


def decoded(name: str, raw: list[Msg], accepted: list[float]) -> list[dict]:
    """The signals (raw values) of the frames of ``name`` at the instants ``accepted``,
    among ``raw``, every frame of the ID."""
    msg = DB.get_message_by_name(name)
    by_t = {m.t: m for m in raw}
    return [DB.decode_message(msg.frame_id, by_t[t].data, decode_choices=False) for t in accepted]


# The TCU's clamp-force check on ACT1/ACT2_Status, as the DBC states it: a force above
# FORCE_MIN_N with the motor short of LOWEST_KISS_RAD, and how close to that bound a frame
# may go either way (the signal's resolution is 0.002 rad).
_force = re.search(r"NormalForce above (\d+) N while \w+ is below (\d+) rad",
                   DB.get_message_by_name("ACT1_Status").comment or "")
assert _force, "the DBC states the TCU's force check"
FORCE_MIN_N, LOWEST_KISS_RAD = float(_force[1]), float(_force[2])
FORCE_EDGE_RAD = 0.01


def force_rejections(c: Campaign, name: str, raw: list[Msg], accepted: list[float], t0: float,
                     t1: float) -> tuple[set, list, list]:
    """The frames of ACT1/ACT2_Status ``name`` (instants among ``accepted``) the TCU reported
    not acting on for a clamp force without the plates touching (ForceImplausible, within 90
    ms after the frame, as speed_rejections), the events with no such frame before them, and
    the frames that break the check beyond doubt with no event after them."""
    k = name[3]
    sure, edge = [], []
    for t, s in zip(accepted, decoded(name, raw, accepted)):
        short = LOWEST_KISS_RAD - s[f"ACT{k}_MotorAngle"]
        if s[f"ACT{k}_NormalForce"] > FORCE_MIN_N and short > -FORCE_EDGE_RAD:
            (sure if short > FORCE_EDGE_RAD else edge).append(t)
    events = [e["wall"] for e in node_events.select(c.tcu_events, "ForceImplausible", message=name)
              if t0 <= e["wall"] < t1 + 0.1]
    refused, unexplained = set(), []
    for w in events:
        near = [t for t in sure + edge if w - 0.09 <= t <= w + 0.002]
        if near:
            refused.add(max(near))
        else:
            unexplained.append(round(w - t0, 3))
    missed = [round(t - t0, 3) for t in sure
              if t0 <= t < t1 and not any(w - 0.09 <= t <= w + 0.002 for w in events)]
    return refused, unexplained, missed


# The interlock's force [N] (tcu/src/strategy/calibration.rs), as the DBC states the TCU's
# confirmation of a clamp on a clutch it holds open.
_interlock = re.search(r"NormalForce above the interlock's (\d+) N", DB.get_message_by_name("ACT1_Status").comment or "")
assert _interlock, "the DBC states the TCU's clamp confirmation"
INTERLOCK_N = float(_interlock[1])


def clamp_holds(c: Campaign, name: str, raw: list[Msg], accepted: list[float], t0: float,
                t1: float) -> tuple[set, list]:
    """The frames of ACT1/ACT2_Status ``name`` (instants among ``accepted``) the TCU held as
    a clamp on a clutch it holds open that the next frame did not repeat (ClampUnconfirmed,
    with the frame's force, within 90 ms after it, as force_rejections), and the events with
    no frame of that force above the interlock's before them."""
    k = name[3]
    forces = [(t, s[f"ACT{k}_NormalForce"]) for t, s in zip(accepted, decoded(name, raw, accepted))]
    held, unexplained = set(), []
    for e in node_events.select(c.tcu_events, "ClampUnconfirmed", message=name):
        w = e["wall"]
        if not t0 <= w < t1 + 0.1:
            continue
        near = [t for t, f in forces if w - 0.09 <= t <= w + 0.002 and f > INTERLOCK_N
                and abs(f - e["force_n"]) < 0.5]
        if near:
            held.add(max(near))
        else:
            unexplained.append(round(w - t0, 3))
    return held, unexplained


def torque_holds(raw: list[Msg], accepted: list[float]) -> set:
    """The ENG_Status frames (instants among ``accepted``) the TCU holds for their torque:
    one more than ENGINE_TORQUE_REACH_NM from the frame acted on last and from the frame
    before it waits for the next to confirm it (DBC), and keeps no link alive until then.
    A genuine frame after a gap in which the torque moved further is one of them."""
    held, acted, seen = set(), None, None
    for t, sig in zip(accepted, decoded("ENG_Status", raw, accepted)):
        v = sig["ENG_Torque"]
        near = [x for x in (acted, seen) if x is not None]
        seen = v
        if acted is None or any(abs(v - x) <= ENGINE_TORQUE_REACH_NM for x in near):
            acted = v
        else:
            held.add(t)
    return held


def speed_rejections(c: Campaign, name: str, raw: list[Msg], accepted: list[float], t0: float,
                     t1: float) -> tuple[set, list]:
    """The frames of ``name`` (instants among ``accepted``, the E2E receiver's replay over
    ``raw``, every frame of the ID) that
    the TCU reported not acting on for their speeds (SpeedImplausible events, on the log's
    clock), and the events for which the frame is no outlier among its accepted neighbours
    (SPEED_OUTLIER): a genuine frame the TCU refused. The frame is the worst outlier within
    90 ms before the event: a DCT_Status event comes at its own frame, an ENG_Status event
    at the next frame accepted after the held one (10 to 30 ms later: the forged counter makes
    the genuine frames after it repeated or out of sequence), and the TCU may wait behind a
    flood for the CPU (50 ms, as for GearImplausible)."""
    kinds = ("SpeedImplausible", "TorqueImplausible") if name == "ENG_Status" else ("SpeedImplausible",)
    events = [e["wall"] for k in kinds for e in node_events.select(c.tcu_events, k, message=name)
              if t0 <= e["wall"] < t1 + 0.1]
    values = decoded(name, raw, accepted)
    def off(k: int) -> float:
        """How far frame k sits from its neighbours' midpoint, in SPEED_OUTLIER's limits
        (over 1: an outlier; a frame beside one is off by about half as much)."""
        if not 0 < k < len(accepted) - 1:
            return 0.0
        return max(abs(values[k][sg] - (values[k - 1][sg] + values[k + 1][sg]) / 2) / lim
                   for sg, lim in SPEED_OUTLIER[name].items())

    rejected, unexplained = set(), []
    for w in events:
        near = [(off(k), k) for k, t in enumerate(accepted) if w - 0.09 <= t <= w + 0.002]
        worst = max(near, default=(0.0, None))
        if worst[0] > 1.0:
            rejected.add(accepted[worst[1]])
        else:
            unexplained.append(round(w - t0, 3))
    return rejected, unexplained


def analyse(c: Campaign) -> dict:
    r: dict = {"failures": [], "period_failures": [], "gap_failures": [], "median_failures": 0, "rows": []}
    fail = r["failures"].append

    # --- 2. plant killed
    t_kill, t_rs = c.ev("kill_plant"), c.ev("restart_plant")
    last_plant = c.last(PLANT_TX, t_kill - 1.0, t_rs)
    assert last_plant, "no plant frame before its kill"
    t_lp = last_plant.t
    before = c.last(["TCU_ClutchCmd"], t_lp - 1.0, t_lp)
    engaged_before = before is not None and FORCE in modes(before)
    f_before = c.last(["ACT1_Status"], t_lp - 0.5, t_lp + 1e-6)
    f2_before = c.last(["ACT2_Status"], t_lp - 0.5, t_lp + 1e-6)
    force_before = max(f_before.sig["ACT1_NormalForce"] if f_before else 0,
                       f2_before.sig["ACT2_NormalForce"] if f2_before else 0)
    opened = c.first("TCU_ClutchCmd", t_lp, lambda m: modes(m) == (OPEN, OPEN))
    first_new_plant = min((m for n in PLANT_TX for m in c.msgs[n] if m.t > t_rs), key=lambda m: m.t, default=None)
    assert first_new_plant, "the restarted plant sent nothing"
    t_np = first_new_plant.t
    fault_on = c.first("TCU_Status", t_lp, lambda m: m.sig["TCU_FaultActive"] == 1)
    p2 = {"engaged_before": engaged_before, "force_before_n": force_before, "mode_before": modes(before) if before else None}
    if not engaged_before:
        fail(f"plant kill: no clutch in Force mode before the kill ({p2})")
    if opened is None:
        fail("plant kill: the TCU never commanded both clutches Open")
    else:
        p2["safe_ms"] = (opened.t - t_lp) * 1e3
        # the TCU_ClutchCmd before the Open one: is the Open frame on the TCU's 10 ms grid?
        prev = c.last(["TCU_ClutchCmd"], opened.t - 0.1, opened.t)
        p2["open_after_prev_cmd_ms"] = (opened.t - prev.t) * 1e3 if prev else None
        p2["detect_deadline_ms"] = 25.0
        not_open = [m for m in c.between("TCU_ClutchCmd", opened.t, t_np) if modes(m) != (OPEN, OPEN)]
        if not_open:
            fail(f"plant kill: {len(not_open)} TCU_ClutchCmd not Open while the plant was gone")
    if fault_on is None:
        fail("plant kill: TCU_FaultActive never 1")
    else:
        p2["fault_ms"] = (fault_on.t - t_lp) * 1e3
        gone = c.between("TCU_Status", fault_on.t, t_np)
        # TCU_ActiveDtc is the most recent active DTC: a DriverInputsLost raised meanwhile
        # by a late driver frame shows instead of PlantStatusLost until it heals.
        bad = [m for m in gone if m.sig["TCU_FaultActive"] != 1
               or int(m.sig["TCU_ActiveDtc"]) not in (DTC_PLANT_LOST, DTC_DRIVER_LOST)]
        p2["status_while_gone"] = len(gone)
        p2["status_c100"] = sum(1 for m in gone if int(m.sig["TCU_ActiveDtc"]) == DTC_PLANT_LOST)
        if bad:
            fail(f"plant kill: {len(bad)} of {len(gone)} TCU_Status while the plant was gone lack "
                 f"FaultActive=1/ActiveDtc=0x{DTC_PLANT_LOST:X}, e.g. {bad[0].sig}")
        if p2["status_c100"] < 0.5 * len(gone):
            fail(f"plant kill: ActiveDtc 0x{DTC_PLANT_LOST:X} in only {p2['status_c100']} of {len(gone)} TCU_Status")
    healed = c.first("TCU_Status", t_np, lambda m: m.sig["TCU_FaultActive"] == 0)
    forced = c.first("TCU_ClutchCmd", t_np, lambda m: FORCE in modes(m))
    t_kt = c.ev("kill_tcu")
    if healed is None or healed.t > t_kt:
        fail("plant restart: the fault did not heal before the TCU kill")
    else:
        p2["heal_ms"] = (healed.t - t_np) * 1e3
    if forced is None or forced.t > t_kt:
        fail("plant restart: no Force mode commanded again before the TCU kill")
    else:
        p2["force_again_ms"] = (forced.t - t_np) * 1e3
    p2["plant_gap_s"] = t_np - t_lp
    r["plant_kill"] = p2

    # --- 3. TCU killed
    t_rt = c.ev("restart_tcu")
    last_cmd = c.last(["TCU_ClutchCmd"], t_kt - 1.0, t_rt)
    assert last_cmd, "no TCU_ClutchCmd before the TCU kill"
    t_lt = last_cmd.t
    a1 = c.last(["ACT1_Status"], t_lt - 0.5, t_lt + 1e-6)
    a2 = c.last(["ACT2_Status"], t_lt - 0.5, t_lt + 1e-6)
    f0 = (a1.sig["ACT1_NormalForce"], a2.sig["ACT2_NormalForce"])
    p3 = {"forces_before_n": f0, "modes_before": modes(last_cmd)}
    first_new_tcu = min((m for n in TCU_TX for m in c.msgs[n] if m.t > t_rt), key=lambda m: m.t, default=None)
    assert first_new_tcu, "the restarted TCU sent nothing"
    t_nt = first_new_tcu.t
    if max(f0) < 50:
        fail(f"TCU kill: no clutch engaged (forces {f0} N) when the TCU was killed")
    lost = c.first("PLANT_Diag", t_lt, lambda m: m.sig["PLANT_Diag_CommandsLost"] == 1)
    if lost is None or lost.t > t_nt:
        fail("TCU kill: PLANT_Diag_CommandsLost never 1")
    else:
        p3["diag_lost_ms"] = (lost.t - t_lt) * 1e3
    low = []
    react = []
    for k, name in ((0, "ACT1_Status"), (1, "ACT2_Status")):
        key = f"ACT{k + 1}_NormalForce"
        seq = c.between(name, t_lt, t_nt)
        i = next((j for j, m in enumerate(seq) if m.sig[key] < 50.0), None)
        if i is None:
            fail(f"TCU kill: {key} never below 50 N")
            continue
        low.append(seq[i].t)
        if f0[k] >= 50.0:
            # the release: the first frame of the falling run that ends below 50 N
            j = i
            while j > 0 and seq[j - 1].sig[key] > seq[j].sig[key]:
                j -= 1
            react.append(seq[min(j + 1, i)].t)
        after = [x for x in seq[i:] if x.sig[key] >= 50.0]
        if after:
            fail(f"TCU kill: {key} back over 50 N while the TCU was gone ({after[0].sig[key]} N)")
    if react:
        p3["react_ms"] = (min(react) - t_lt) * 1e3
    else:
        fail("TCU kill: no actuator released")
    if len(low) == 2:
        p3["released_ms"] = (max(low) - t_lt) * 1e3
        if "react_ms" in p3:
            p3["release_time_ms"] = p3["released_ms"] - p3["react_ms"]
    back = c.first("PLANT_Diag", t_nt, lambda m: m.sig["PLANT_Diag_CommandsLost"] == 0)
    if back is None or back.t > c.ev("link_down"):
        fail("TCU restart: PLANT_Diag_CommandsLost did not return to 0")
    else:
        p3["diag_back_ms"] = (back.t - t_nt) * 1e3
    # Commands followed again: a Force command over 200 N, then the reported force
    # within 20 % (or 100 N) of it.
    follow = None
    for m in c.between("TCU_ClutchCmd", t_nt, c.ev("link_down")):
        for k in (0, 1):
            if modes(m)[k] == FORCE and m.sig[f"TCU_C{k + 1}_ForceTarget"] >= 200.0:
                target = m.sig[f"TCU_C{k + 1}_ForceTarget"]
                a = c.first(f"ACT{k + 1}_Status", m.t, lambda x: abs(x.sig[f"ACT{k + 1}_NormalForce"] - target) <= max(100.0, 0.2 * target), m.t + 0.5)
                if a:
                    follow = (a.t, k + 1, target)
                    break
        if follow:
            break
    if follow is None:
        fail("TCU restart: the actuators never followed a Force command again")
    else:
        p3["follow_ms"] = (follow[0] - t_nt) * 1e3
        p3["follow_clutch"] = follow[1]
    p3["tcu_gap_s"] = t_nt - t_lt
    r["tcu_kill"] = p3

    # --- 4. link down / up
    t_dn, t_up, t_upd = c.ev("link_down"), c.ev("link_up"), c.ev("link_up_done")
    chk = c.ev_fields("link_check")
    p4 = {"alive": chk}
    for k in ("plant", "tcu", "drive", "candump"):
        if chk.get(k) != "1":
            fail(f"link down/up: {k} died ({chk})")
    starts = [n for _, n, _ in c.events if n in ("plant_started", "tcu_started")]
    if len(starts) != 4:
        fail(f"link down/up: unexpected restarts {starts}")
    last_before = c.last(TCU_TX | PLANT_TX, t_dn - 1.0, t_up)
    ftcu = min((m for n in TCU_TX for m in c.msgs[n] if m.t > t_up), key=lambda m: m.t, default=None)
    fpl = min((m for n in PLANT_TX for m in c.msgs[n] if m.t > t_up), key=lambda m: m.t, default=None)
    if ftcu is None or fpl is None:
        fail("link down/up: cyclic frames did not resume")
    else:
        p4["tcu_resume_ms"] = (ftcu.t - t_up) * 1e3
        p4["plant_resume_ms"] = (fpl.t - t_up) * 1e3
        p4["ip_up_ms"] = (t_upd - t_up) * 1e3
        p4["silence_s"] = min(ftcu.t, fpl.t) - last_before.t
        med, gap, n = periods(c.between("TCU_ClutchCmd", t_upd + 1.0, t_upd + 3.5))
        p4["cmd_period_after_ms"] = (med, gap, n)
        if abs(med - CYCLE_MS["TCU_ClutchCmd"]) > 0.05 * CYCLE_MS["TCU_ClutchCmd"]:
            fail(f"link down/up: TCU_ClutchCmd period {med:.2f} ms after up")
    # what the TCU made of it: the plant's status stopped for 2 s
    p4["fault_after_up"] = any(m.sig["TCU_FaultActive"] for m in c.between("TCU_Status", t_up, t_up + 0.2))
    healed4 = c.first("TCU_Status", t_up + 0.05, lambda m: m.sig["TCU_FaultActive"] == 0)
    if healed4:
        p4["heal_after_up_ms"] = (healed4.t - t_up) * 1e3
    r["link"] = p4

    # --- 5. flood
    t_fs, t_fe = c.ev("flood_start"), c.ev("flood_end")
    window = [f for f in c.frames if t_fs <= f.timestamp < t_fe]
    ours = sum(len(c.between(n, t_fs, t_fe)) for n in ID)
    first_flood = next((f.timestamp for f in window if f.arbitration_id not in ID.values() or f.arbitration_id == 0), t_fs)
    dur = t_fe - first_flood
    flood_frames = len(window) - ours
    p5 = {"flood_frames": flood_frames, "duration_s": dur, "rate_fps": flood_frames / dur if dur > 0 else 0,
          "candump_drops": c.drops_reported, "periods": {}}
    t0, t1 = first_flood + 0.1, t_fe
    r["flood_window"] = (t0, t1)
    for name in ("TCU_ClutchCmd", "TCU_Status", "TCU_GearCmd", "TCU_Diag"):
        cyc = CYCLE_MS[name]
        med, gap, n = periods(c.between(name, t0, t1))
        p5["periods"][name] = (med, gap, n)
        if abs(med - cyc) > 0.05 * cyc:
            r["period_failures"].append(f"flood: {name} median period {med:.2f} ms (cycle {cyc} ms)")
            r["median_failures"] += 1
        if gap > 3 * cyc:
            r["period_failures"].append(f"flood: {name} gap {gap:.1f} ms over 3 cycles ({3 * cyc} ms)")
            ps = analysis.period_stats([m.t for m in c.between(name, t0, t1)], min_frames=2)
            r["gap_failures"].append((name, ps.max_gap_at, ps.max_gap_at + ps.max_gap, cyc))
    p5["stalls_ms"] = [round(d * 1e3, 1) for _, d in c.silences(t0, t1, 0.030)]
    d0 = c.last(["TCU_Diag"], t_fs - 1.0, t_fs)
    d1 = c.last(["TCU_Diag"], t_fe - 0.5, t_fe + 0.3)
    keys = ("TCU_Diag_Unknown", "TCU_Diag_Malformed", "TCU_Diag_E2eDropped", "TCU_Diag_Timeouts")
    if d0 and d1:
        grow = {k: int(d1.sig[k] - d0.sig[k]) for k in keys}
        p5["tcu_counters"] = grow
        reads = {ID[n] for n in TCU_READS}
        diag = {m.frame_id for m in DB.messages if m.dbc and any(k in m.dbc.attributes for k in ("DiagRequest", "DiagResponse"))}
        dbc_len = {m.frame_id: m.length for m in DB.messages if not m.is_extended_frame}
        transport = lambda f: f.arbitration_id in diag and 1 <= len(f.data) <= dbc_len[f.arbitration_id]  # noqa: E731

        def log_expected(lo: float, hi: float) -> dict[str, int]:
            """What the log says the TCU may have counted between two of its TCU_Diag frames.
            Upper bounds, by the rules of dct_dbc::receive (every DBC message, not only the
            cyclic ones): a DBC ID with a length other than the DBC's is malformed, except a
            diagnostic message's 1 to 8 bytes (ISO-TP, unpadded), which a node that does not
            serve that ID ignores; an ID not in the DBC, or one the TCU does not read, is
            unknown (its own frames excepted: it never receives them). The TCU may count
            fewer (frames lost in its socket under the flood), never more."""
            span = [f for f in c.frames if lo < f.timestamp <= hi]
            own = sum(len(c.between(n, lo + 1e-9, hi + 1e-9)) for n in TCU_TX)
            std = [f for f in span if not f.is_extended]
            return {
                "TCU_Diag_Unknown": sum(1 for f in std if f.arbitration_id not in dbc_len or transport(f)
                                        or (f.arbitration_id not in reads and len(f.data) == dbc_len[f.arbitration_id]))
                + sum(1 for f in span if f.is_extended) - own,
                "TCU_Diag_Malformed": sum(1 for f in std if f.arbitration_id in dbc_len
                                          and len(f.data) != dbc_len[f.arbitration_id] and not transport(f)),
                # frames of the protected messages the TCU checks with a wrong CRC (frames with a
                # valid CRC but a wrong counter are dropped too, and not in this count)
                "TCU_Diag_E2eDropped": sum(1 for f in span if f.arbitration_id in CHECKED and len(f.data) == 8
                                           and not genuine(DB, CHECKED[f.arbitration_id], bytes(f.data))),
            }

        # A counter saturates at its signal's maximum (16 bits): each is compared with the log
        # up to its last TCU_Diag below that, and the table says when it saturated.
        diag_msg = DB.get_message_by_name("TCU_Diag")
        p5["log_expected"], p5["saturated_after_s"] = {}, {}
        expected_by_end: dict[float, dict[str, int]] = {}  # one pass over the log per window end
        for k in keys[:3]:
            top = diag_msg.get_signal_by_name(k).maximum
            below = [m for m in c.between("TCU_Diag", d0.t, d1.t + 1e-9) if m.sig[k] < top]
            last = below[-1] if below else d0
            if last.t not in expected_by_end:
                expected_by_end[last.t] = log_expected(d0.t, last.t)
            p5["log_expected"][k] = (int(last.sig[k] - d0.sig[k]), expected_by_end[last.t][k])
            if d1.sig[k] >= top:
                p5["saturated_after_s"][k] = round(last.t - first_flood, 1)
        for k in keys[:3]:
            if grow[k] <= 0:
                fail(f"flood: {k} did not grow ({grow[k]})")
    else:
        fail("flood: no TCU_Diag around the flood")
    pd0 = c.last(["PLANT_Diag"], t_fs - 1.0, t_fs)
    pd1 = c.last(["PLANT_Diag"], t_fe - 0.5, t_fe + 0.3)
    if pd0 and pd1:
        p5["plant_counters"] = {k: int(pd1.sig[k] - pd0.sig[k]) for k in
                                ("PLANT_Diag_Unknown", "PLANT_Diag_Malformed", "PLANT_Diag_E2eDropped", "PLANT_Diag_Timeouts")}
    fl_st = c.between("TCU_Status", t0, t1)
    p5["fault_frames"] = sum(1 for m in fl_st if m.sig["TCU_FaultActive"])
    p5["status_frames"] = len(fl_st)
    p5["dtcs"] = sorted({hex(int(m.sig["TCU_ActiveDtc"])) for m in fl_st if m.sig["TCU_FaultActive"]})
    p5["gears"] = gear_states(fl_st)
    # The TCU's gear state changes only through its own shifts during the flood.
    plant_losses = sorted(t for n in ("ENG_Status", "DCT_Status", "ACT1_Status", "ACT2_Status")
                          for t in c.tcu_loss_times(n))
    foreign, changes = foreign_gear_changes(fl_st, c.between("TCU_GearCmd", t0 - 1.0, t1), plant_losses)
    p5["gear_changes"] = [(round(t - t0, 3), a, b) for t, a, b in changes]
    p5["foreign_gear_changes"] = [(round(t - t0, 3), a, b) for t, a, b in foreign]
    # A random flood frame on DCT_Status's ID passes E2E profile 1 (8-bit CRC, counter
    # window) now and then: about 1 in 256 of those with the right length. When its gears
    # are not the plant's, the TCU rightly raises GearImplausible and keeps its own gears
    # (foreign_gear_changes). Such an impostor is a frame the TCU's receiver accepts
    # (dct_tools.e2e.Receiver replayed over every frame of the ID, as the TCU saw them)
    # whose gears differ from both accepted neighbours' (the plant changes one shaft's
    # gear at a time and keeps it for cycles). Every GearImplausible the TCU raised in the
    # flood (its DtcRaised events, on the same guest clock as the log) must come within
    # 50 ms after one (the TCU acts on its next 10 ms cycle; the events are written by the
    # process after that, and the TCU process may wait behind the flood for the CPU).
    raw = c.raw(STATUS, t0 - 1.0, t1)
    accepted_t: list[float] = []
    simulate_receiver(raw, c.tcu_loss_times(STATUS.name), t0, t1, accepted=accepted_t, name=STATUS.name)
    by_t = {m.t: m for m in raw}
    st = [by_t[t] for t in accepted_t]
    shafts = [(int(sig["DCT_OddGearEngaged"]), int(sig["DCT_EvenGearEngaged"]))
              for sig in (DB.decode_message(STATUS.frame_id, m.data, decode_choices=False) for m in st)]
    odd_ones = [k for k in range(1, len(st) - 1) if shafts[k] != shafts[k - 1] and shafts[k] != shafts[k + 1]]
    impostors = [st[k].t for k in odd_ones]
    raised = [e["wall"] for e in node_events.select(c.tcu_events, "DtcRaised", code=DTC_GEAR) if t0 <= e["wall"] < t1]
    p5["impostors"] = [(round(st[k].t - t0, 3), shafts[k]) for k in odd_ones]
    p5["gear_dtc_frames"] = sum(1 for m in fl_st if int(m.sig["TCU_ActiveDtc"]) == DTC_GEAR)
    p5["gear_dtc_raised"] = len(raised)
    p5["gear_dtc_unexplained"] = [round(t - t0, 3) for t in raised if not any(0 <= t - ti <= 0.05 for ti in impostors)]
    # The same for the driver's DRV_Inputs: a flood frame E2E accepts whose lever position
    # (one the table has: 5..14 are counted malformed) differs from both accepted
    # neighbours' (the driver holds the lever in D through the flood). In a CI run one said
    # N in 4th and the TCU went to neutral for 0.44 s; a new position now needs two frames
    # in a row. Each such frame must be answered by a LeverUnconfirmed event within 50 ms
    # (the next frame, 10 ms later, not repeating it), and each event must follow one.
    raw_drv = c.raw(DRV, t0 - 1.0, t1)
    drv_acc: list[float] = []
    simulate_receiver(raw_drv, c.tcu_loss_times(DRV.name), t0, t1, accepted=drv_acc, name=DRV.name)
    drv_by_t = {m.t: m for m in raw_drv}
    drv_st = [drv_by_t[t] for t in drv_acc]
    levers = [int(DB.decode_message(DRV.frame_id, m.data, decode_choices=False)["DRV_Selector"]) for m in drv_st]
    lever_odd = [k for k in range(1, len(drv_st) - 1)
                 if levers[k] != levers[k - 1] and levers[k] != levers[k + 1] and not 5 <= levers[k] <= 14]
    # The TCU reports one at the next frame it accepts (a forged counter makes the genuine
    # frames after it repeated or out of sequence: 10 to 30 ms later), or at a loss of the
    # driver's frames; one within 0.3 s after such a loss came while the TCU was recovering
    # and took no frame at all, and is not judged.
    drv_lost = c.tcu_loss_times(DRV.name)
    recovering = [k for k in lever_odd if any(0 <= drv_st[k].t - tl <= 0.3 for tl in drv_lost)]
    lever_odd = [k for k in lever_odd if k not in recovering]
    unconfirmed = [e["wall"] for e in node_events.select(c.tcu_events, "LeverUnconfirmed")
                   if t0 <= e["wall"] < t1 + 0.1]
    p5["lever_impostors"] = [(round(drv_st[k].t - t0, 3), levers[k]) for k in lever_odd]
    p5["lever_impostors_recovering"] = len(recovering)
    p5["lever_unconfirmed"] = len(unconfirmed)
    # From the next accepted frame (or the frame itself, for a loss right after it).
    p5["lever_impostors_acted_on"] = [round(drv_st[k].t - t0, 3) for k in lever_odd
                                      if not any(0 <= tu - drv_st[k + 1].t <= 0.05 or 0 <= tu - drv_st[k].t <= 0.05
                                                 for tu in unconfirmed)]
    p5["lever_unconfirmed_unexplained"] = [round(tu - t0, 3) for tu in unconfirmed
                                           if not any(0 <= tu - drv_st[k].t <= 0.1 for k in lever_odd + recovering)]
    if p5["lever_impostors_acted_on"] or p5["lever_unconfirmed_unexplained"]:
        fail(f"flood: forged lever positions {p5['lever_impostors']} against LeverUnconfirmed events at "
             f"{[round(t - t0, 3) for t in unconfirmed]}")
    outside_lever = [(k, round(e["wall"] - t0, 3)) for k in ("LeverUnconfirmed", "ShiftRequestUnconfirmed")
                     for e in node_events.select(c.tcu_events, k) if not t_fs <= e["wall"] < t_fe + 0.1]
    if outside_lever:
        fail(f"flood: LeverUnconfirmed or ShiftRequestUnconfirmed outside the flood, where the driver's frames are "
             f"its own: {outside_lever}")
    if foreign:
        fail(f"flood: the TCU's gear changed without a shift of its own: {p5['foreign_gear_changes']}")
    # The TCU cannot count more unknown or malformed frames than the bus carried.
    for k, (got, most) in p5.get("log_expected", {}).items():
        if k != "TCU_Diag_E2eDropped" and got > most:
            fail(f"flood: {k} +{got}, more than the log's {most}")
    # Each loss the TCU detected in the flood (a plant status or the driver's inputs) must be
    # real: the message's frames that E2E accepts (its receiver replayed over every frame of
    # the ID, the state machine included) had none for 25 ms (less TCU_LATE_S) before it.
    # Each TCU_FaultActive must follow such a loss within 0.5 s. (In a CI run four flood
    # frames on DRV_Inputs' ID with wrong CRCs came within 22 ms, among the driver's: 3
    # errors in the state machine's window of 4 made it INVALID, the TCU dropped the next
    # two genuine frames as its DBC says, and rightly raised DriverInputsLost for 3
    # TCU_Status, which this check called unexplained while it knew only plant losses.)
    losses, unexplained = [], []
    for n in PLANT_STATUS + (DRV.name,):
        msg = DB.get_message_by_name(n)
        lost_at = c.tcu_loss_times(n)
        acc: list[float] = []
        raw_n = c.raw(msg, t0 - 1.0, t1 + 0.5)
        simulate_receiver(raw_n, lost_at, t0, t1, accepted=acc, name=n)
        if n in SPEED_OUTLIER:
            # Frames the TCU refused for their speeds do not keep the link alive either.
            refused, wrong = speed_rejections(c, n, raw_n, acc, t0, t1)
            p5.setdefault("speed_refused", {})[n] = len(refused)
            p5.setdefault("speed_refused_wrongly", {})[n] = wrong
            if n == "ENG_Status":
                held = torque_holds(raw_n, acc) - refused
                p5["torque_held"] = len(held)
                refused |= held
            acc = [a for a in acc if a not in refused]
        if n.startswith("ACT"):
            # ... nor do clamp forces without the plates touching.
            refused, wrong, missed = force_rejections(c, n, raw_n, acc, t0, t1)
            p5.setdefault("force_refused", {})[n] = len(refused)
            if wrong or missed:
                fail(f"flood: {n}: ForceImplausible without a frame clamping short of any kiss point at {wrong}; "
                     f"such frames without one at {missed}")
            acc = [a for a in acc if a not in refused]
            # ... nor does a clamp on a clutch held open until the next frame repeats it.
            held, wrong = clamp_holds(c, n, raw_n, acc, t0, t1)
            p5.setdefault("clamp_held", {})[n] = len(held)
            if wrong:
                fail(f"flood: {n}: ClampUnconfirmed without a frame of its force before it at {wrong}")
            acc = [a for a in acc if a not in held]
        for tl in (t for t in lost_at if t0 <= t < t1):
            before = [a for a in acc if a < tl]
            gap = tl - before[-1] if before else float("inf")
            entry = (n, round(tl - t0, 3), round(gap * 1e3, 1))
            losses.append(entry)
            if gap < 0.025 - TCU_LATE_S:
                unexplained.append(entry)
    p5["losses"] = sorted(losses, key=lambda x: x[1])
    wrongly = {n: w for n, w in p5.get("speed_refused_wrongly", {}).items() if w}
    if wrongly:
        fail(f"flood: SpeedImplausible or TorqueImplausible without a frame off its neighbours' values at {wrongly}")
    outside = [(e["message"], round(e["wall"] - t0, 3))
               for k in ("SpeedImplausible", "TorqueImplausible", "ForceImplausible", "ClampUnconfirmed")
               for e in node_events.select(c.tcu_events, k)
               if not t_fs <= e["wall"] < t_fe + 0.1]
    if outside:
        fail(f"flood: Speed-, Torque-, ForceImplausible or ClampUnconfirmed outside the flood, where every frame is "
             f"the plant's: "
             f"{outside}")
    if unexplained:
        fail(f"flood: the TCU lost {unexplained} with E2E-valid frames less than 25 ms before")
    # ... or, with GearImplausible as its DTC, an impostor (above) within 0.5 s before it: the
    # TCU's right answer to a forged gear that E2E could not catch (in a CI run, 1 impostor
    # claiming gears (7, 1) gave GearImplausible in 2 TCU_Status, which this check called
    # unexplained while it only knew losses).
    # Losses up to 0.5 s before the judged window explain too: one in the flood's first 0.1 s
    # still has its fault frames after it. They are not judged real above, because the
    # refusals that check takes out of the accepted frames are counted in the window only.
    any_lost = sorted(t for n in PLANT_STATUS + (DRV.name,) for t in c.tcu_loss_times(n) if t0 - 0.5 <= t < t1)

    def explained(m) -> bool:
        if any(0 <= m.t - tl <= 0.5 for tl in any_lost):
            return True
        return int(m.sig["TCU_ActiveDtc"]) == DTC_GEAR and any(0 <= m.t - ti <= 0.5 for ti in impostors)

    odd_faults = [m for m in fl_st if m.sig["TCU_FaultActive"] and not explained(m)]
    p5["unexplained_fault_frames"] = len(odd_faults)
    if odd_faults:
        # Say which frames, their DTCs and the nearest loss (or impostor, for GearImplausible)
        # either side, so that one failing run tells a late clear or a late event stamp from a
        # fault with no cause.
        def nearest(m) -> str:
            ts = any_lost + (impostors if int(m.sig["TCU_ActiveDtc"]) == DTC_GEAR else [])
            if not ts:
                return "no loss or impostor at all"
            t = min(ts, key=lambda t: abs(m.t - t))
            d = (m.t - t) * 1e3
            return f"{abs(d):.1f} ms {'after' if d >= 0 else 'before'} the nearest loss or impostor"
        said = [(round(m.t - t0, 3), hex(int(m.sig["TCU_ActiveDtc"])), nearest(m)) for m in odd_faults[:5]]
        fail(f"flood: TCU_FaultActive in {len(odd_faults)} TCU_Status with no loss or impostor "
             f"within 0.5 s before them (s from the judged window's start, DTC, cause): {said}")
    r["flood"] = p5

    # --- 6. injection
    inj = c.inject
    begin = {k: t for t, w, k in inj if w == "begin"}
    end = {k: t for t, w, k in inj if w == "end"}
    counts = {}
    for t, w, rest in inj:
        if w in ("crc", "repeat", "jump"):
            counts[w] = counts.get(w, 0) + 1
    p6 = {"sent": counts}
    if set(begin) != {"crc", "repeat", "jump"} or set(end) != set(begin):
        fail(f"injection: incomplete ({counts})")
        r["inject"] = p6
        return r
    expect = {"crc": counts["crc"], "repeat": counts["repeat"], "jump": counts["jump"]}
    order = ["crc", "repeat", "jump"]
    base = c.last(["TCU_Diag"], begin["crc"] - 1.0, begin["crc"])
    marks = [base]
    for k in order:
        # the first Diag sent at least 150 ms after the kind's last frame (100 ms cycle)
        marks.append(c.first("TCU_Diag", end[k] + 0.15))
    if any(m is None for m in marks):
        fail("injection: TCU_Diag missing around the injection")
        r["inject"] = p6
        return r
    got = {k: int(marks[i + 1].sig["TCU_Diag_E2eDropped"] - marks[i].sig["TCU_Diag_E2eDropped"]) for i, k in enumerate(order)}
    total = int(marks[-1].sig["TCU_Diag_E2eDropped"] - base.sig["TCU_Diag_E2eDropped"])
    drv_all = c.raw(DRV, begin["crc"] - 0.5)
    losses = c.tcu_loss_times("DRV_Inputs")
    accepted: list[float] = []
    sim, resyncs = simulate_receiver(drv_all, losses, base.t, marks[-1].t, accepted=accepted)
    per_sim = {k: simulate_receiver(drv_all, losses, marks[i].t, marks[i + 1].t) for i, k in enumerate(order)}
    n = sum(counts.values())
    # Each injected frame is dropped once, and E2E_P01Check keeps the last valid counter
    # after a repeat or a jump, so the genuine frame after it is in sequence; the bound
    # keeps room for one more drop per repeat or jump (a genuine frame delayed behind it).
    p6.update(dropped=got, expected=expect, total=total, simulated=sim, resyncs=resyncs,
              simulated_per_kind=per_sim, bound=(n, n + counts["repeat"] + counts["jump"]))
    p6["bad_crc_in_log"] = sum(1 for m in drv_all if base.t < m.t <= marks[-1].t and not e2e.check(DB, DRV.name, m.data))
    for k in order:
        if counts[k] != N_INJECT:
            fail(f"injection: {counts[k]} {k} frames sent, not {N_INJECT}")
        # Exact unless DRV_Inputs timed out meanwhile (a VM stall): the TCU then forgets
        # the sequence, and which queued frame comes after that is not in the log.
        if abs(got[k] - per_sim[k][0]) > per_sim[k][1]:
            fail(f"injection: {k}: TCU_Diag_E2eDropped +{got[k]}, the receiver replayed over the log drops "
                 f"{per_sim[k][0]} ({per_sim[k][1]} resyncs)")
        # The nominal count holds exactly when nothing else disturbed the sequence: no
        # DRV_Inputs timeout (the TCU then accepts the next frame whatever its counter)
        # and no DRV_Inputs frame that reached the bus out of order (a stalled vCPU
        # delivers its backlog late: the log then shows a timestamp going backwards).
        # Otherwise every injected frame must still have been dropped.
        lo_k, hi_k = marks[order.index(k)].t, marks[order.index(k) + 1].t
        span = [m.t for m in drv_all if lo_k < m.t <= hi_k]
        late = sum(1 for a, b in zip(span, span[1:]) if b < a)
        p6.setdefault("out_of_order", {})[k] = late
        if per_sim[k][1] == 0 and late == 0:
            if got[k] != expect[k]:
                fail(f"injection: {k}: TCU_Diag_E2eDropped +{got[k]}, expected +{expect[k]}")
        elif got[k] < counts[k]:
            fail(f"injection: {k}: TCU_Diag_E2eDropped +{got[k]} < {counts[k]} injected")
    if abs(total - sim) > resyncs:
        fail(f"injection: TCU dropped {total}, the receiver replayed over the log drops {sim} ({resyncs} resyncs)")
    if not p6["bound"][0] <= total <= p6["bound"][1] and not (resyncs or any(p6["out_of_order"].values())):
        fail(f"injection: {total} dropped outside {p6['bound']}")
    t0, t1 = begin["crc"], end["jump"] + 0.5
    ist = c.between("TCU_Status", t0, t1)
    faults = [m for m in ist if m.sig["TCU_FaultActive"]]
    p6["dtcs"] = sorted({hex(int(m.sig["TCU_ActiveDtc"])) for m in faults})
    seq = gear_states(ist)
    p6["gears"] = sorted(set(seq))
    p6["fault_frames"] = len(faults)
    p6["timeouts"] = int(marks[-1].sig["TCU_Diag_Timeouts"] - base.sig["TCU_Diag_Timeouts"])
    p6["modes"] = sorted({modes(m) for m in c.between("TCU_ClutchCmd", t0, t1)})
    # A timeout is justified when a monitored message really had no valid frame for
    # about 25 ms. The TCU stamps a frame when it processes it, not with its arrival
    # time on the bus, so a TCU woken a few ms late sees a gap longer than the log's:
    # TCU_LATE_S of tolerance. For DRV_Inputs only the frames the E2E check accepts
    # count: a dropped frame between two genuine ones leaves no gap, but a genuine
    # frame dropped (a VM stall reordering frames) leaves 20 ms, so a driver frame
    # late by over 5 ms then trips the timeout.
    # Faults are allowed only after such a gap (and are reported).

    def gaps_over(ts: list[float], lim: float) -> list[tuple[float, float]]:
        return [(a, b) for a, b in zip(ts, ts[1:]) if b - a > lim and b > t0 - 0.5 and a < t1]
    drv_gaps = gaps_over(accepted, 0.025 - TCU_LATE_S)
    plant_gaps = [g for n in ("ACT1_Status", "ACT2_Status", "ENG_Status", "DCT_Status")
                  for g in gaps_over([m.t for m in c.msgs[n]], 0.025 - TCU_LATE_S)]
    stalls = c.silences(t0 - 0.1, t1, 0.020)
    p6["stalls"] = [(round(a - t0, 3), round(d * 1e3, 1)) for a, d in stalls]
    dropped_in = lambda a, b: any(a < m.t < b for m in drv_all if m.t not in set(accepted))  # noqa: E731
    p6["drv_gaps_ms"] = [(round(a - t0, 3), round((b - a) * 1e3, 1), "E2E drop inside" if dropped_in(a, b) else "late frame")
                         for a, b in drv_gaps]
    p6["plant_gaps_ms"] = [(round(a - t0, 3), round((b - a) * 1e3, 1)) for a, b in plant_gaps]
    justified = drv_gaps + plant_gaps
    unexplained = [m for m in faults if not any(a + 0.025 - TCU_LATE_S <= m.t <= b + 0.3 for a, b in justified)]
    p6["unexplained_fault_frames"] = len(unexplained)
    # the gap behind each fault episode (its first TCU_Status with the flag)
    why = []
    for i, m in enumerate(faults):
        if i and m.t - faults[i - 1].t < 0.05:
            continue
        pool = plant_gaps if int(m.sig["TCU_ActiveDtc"]) == DTC_PLANT_LOST else drv_gaps
        g = [(a, b) for a, b in pool or justified if a + 0.025 - TCU_LATE_S <= m.t <= b + 0.3]
        if g:
            a, b = max(g, key=lambda x: x[0])
            kind = "DRV_Inputs" if (a, b) in drv_gaps and pool is drv_gaps else "plant status"
            cause = "E2E drop inside" if kind == "DRV_Inputs" and dropped_in(a, b) else "late frames"
            why.append((hex(int(m.sig["TCU_ActiveDtc"])), kind, cause, (b - a) * 1e3))
    p6["fault_causes"] = why
    summary = {}
    for dtc, kind, cause, ms in why:
        n, mx = summary.get((dtc, kind, cause), (0, 0.0))
        summary[(dtc, kind, cause)] = (n + 1, max(mx, ms))
    p6["fault_summary"] = [f"{n}x {dtc} after a {kind} gap ({cause}, longest {mx:.1f} ms)"
                           for (dtc, kind, cause), (n, mx) in sorted(summary.items())]
    if unexplained:
        fail(f"injection: TCU_FaultActive in {len(unexplained)} TCU_Status with no monitored message "
             f"missing for 25 ms (DTC {hex(int(unexplained[0].sig['TCU_ActiveDtc']))})")
    if p6["timeouts"] and not justified:
        fail(f"injection: TCU_Diag_Timeouts +{p6['timeouts']} with no monitored message missing for 25 ms")
    # The car still accelerates at the campaign's steady throttle (the paper plant reaches
    # its top gear only after about a minute), so the schedule may upshift meanwhile; the
    # injected frames must cause no other gear change: every (actual, target) state moves
    # up by at most one gear, and never down.
    p6["gear_sequence"] = seq
    bad = [(a, b) for a, b in zip(seq, seq[1:])
           if not (b[0] >= a[0] and b[1] >= a[1] and b[1] - b[0] in (0, 1) and b[0] - a[0] <= 1)]
    if bad:
        fail(f"injection: a gear change other than a schedule upshift during the injection ({seq})")
    r["inject"] = p6
    # The timing bounds, one list (tests/reliability_bounds.py), in each section's failures.
    r["failures"] += reliability_bounds.violations(r)
    return r


def analyse_status_injection(c: Campaign, r: dict) -> dict:
    """Step 7: forged DCT_Status (wrong CRC, counter jump), each claiming gears the TCU never
    commanded. Each is one drop (P01: WRONGCRC, or WRONGSEQUENCE with the last valid counter
    kept, so the genuine frame after it is in sequence; E2E_SM stays VALID with one error in
    its window of 4), and the car does not notice: no DTC, no gear change but the
    schedule's, the drive never interrupted, the plant's own gears the TCU's."""
    fail = r["failures"].append
    inj = c.inject_status
    begin = {k: t for t, w, k in inj if w == "begin"}
    end = {k: t for t, w, k in inj if w == "end"}
    order = ["crc", "jump"]
    counts = {k: sum(1 for _, w, _ in inj if w == k) for k in order}
    injected = {bytes.fromhex(rest.split("injected=", 1)[1].split()[0]) for _, w, rest in inj
                if w in order and "injected=" in rest}
    p7: dict = {"sent": counts}
    if set(begin) != set(order) or set(end) != set(begin):
        fail(f"status injection: incomplete ({counts})")
        return p7
    base = c.last(["TCU_Diag"], begin["crc"] - 1.0, begin["crc"])
    marks = [base] + [c.first("TCU_Diag", end[k] + 0.15) for k in order]
    if any(m is None for m in marks):
        fail("status injection: TCU_Diag missing around the injection")
        return p7
    got = {k: int(marks[i + 1].sig["TCU_Diag_E2eDropped"] - marks[i].sig["TCU_Diag_E2eDropped"])
           for i, k in enumerate(order)}
    frames = c.raw(STATUS, begin["crc"] - 0.5)
    losses = c.tcu_loss_times(STATUS.name)
    per_sim = {k: simulate_receiver(frames, losses, marks[i].t, marks[i + 1].t, name=STATUS.name)
               for i, k in enumerate(order)}
    p7.update(dropped=got, simulated_per_kind=per_sim)
    for i, k in enumerate(order):
        if counts[k] != N_INJECT:
            fail(f"status injection: {counts[k]} {k} frames sent, not {N_INJECT}")
        span = [m.t for m in frames if marks[i].t < m.t <= marks[i + 1].t]
        late = sum(1 for a, b in zip(span, span[1:]) if b < a)
        p7.setdefault("out_of_order", {})[k] = late
        sim, resyncs = per_sim[k]
        if abs(got[k] - sim) > resyncs:
            fail(f"status injection: {k}: TCU_Diag_E2eDropped +{got[k]}, the receiver replayed over the log drops "
                 f"{sim} ({resyncs} resyncs)")
        # Exactly one drop per forged frame unless DCT_Status timed out meanwhile (a VM
        # stall: the TCU then starts the sequence over) or frames reached the bus out of order.
        if resyncs == 0 and late == 0:
            if got[k] != counts[k]:
                fail(f"status injection: {k}: TCU_Diag_E2eDropped +{got[k]}, expected +{counts[k]}")
        elif got[k] < counts[k]:
            fail(f"status injection: {k}: TCU_Diag_E2eDropped +{got[k]} < {counts[k]} injected")
    # The car's behaviour, from the nodes' genuine frames (the forged ones left out).
    t0, t1 = begin["crc"], end["jump"] + 0.5
    st = c.between("TCU_Status", t0, t1)
    p7["status_frames"] = len(st)
    p7["dtcs"] = sorted({hex(int(m.sig["TCU_ActiveDtc"])) for m in st if m.sig["TCU_FaultActive"]})
    p7["fault_frames"] = sum(1 for m in st if m.sig["TCU_FaultActive"])
    if any(int(m.sig["TCU_ActiveDtc"]) == DTC_GEAR for m in st):
        fail("status injection: DTC GearImplausible: a forged gear got past the E2E check")
    plant_losses = sorted(t for n in ("ENG_Status", "DCT_Status", "ACT1_Status", "ACT2_Status")
                          for t in c.tcu_loss_times(n) if t0 - 0.1 <= t <= t1)
    p7["plant_losses"] = len(plant_losses)
    if p7["fault_frames"] and not plant_losses:
        fail(f"status injection: TCU_FaultActive in {p7['fault_frames']} TCU_Status {p7['dtcs']} with no loss")
    foreign, changes = foreign_gear_changes(st, c.between("TCU_GearCmd", t0 - 1.0, t1), plant_losses)
    p7["gears"] = gear_states(st)
    p7["foreign_gear_changes"] = foreign
    if foreign:
        fail(f"status injection: the TCU's gear changed without a shift of its own: {foreign}")
    both_open = [m for m in c.between("TCU_ClutchCmd", t0, t1) if modes(m) == (OPEN, OPEN)]
    p7["both_open_cmds"] = len(both_open)
    if both_open:
        fail(f"status injection: the drive was interrupted: {len(both_open)} TCU_ClutchCmd with both clutches Open")
    plant = [m for m in c.between("DCT_Status", t0, t1) if m.data not in injected]
    p7["plant_status_frames"] = len(plant)
    cmds = c.between("TCU_GearCmd", t0 - 1.0, t1)
    wrong = []
    for m in plant:
        engaged = (int(m.sig["DCT_OddGearEngaged"]), int(m.sig["DCT_EvenGearEngaged"]))
        recent = [x for x in cmds if m.t - 1.0 <= x.t <= m.t]
        sent = ({int(x.sig["TCU_OddGearTarget"]) for x in recent}, {int(x.sig["TCU_EvenGearTarget"]) for x in recent})
        if any(g != 0 and g not in sent[k] for k, g in enumerate(engaged)) or engaged[0] == FORGED_GEARS[0] \
                or engaged[1] == FORGED_GEARS[1]:
            wrong.append((round(m.t - t0, 3), engaged))
    p7["plant_gears"] = sorted({(int(m.sig["DCT_OddGearEngaged"]), int(m.sig["DCT_EvenGearEngaged"])) for m in plant})
    if wrong or not plant:
        fail(f"status injection: the plant engaged gears the TCU did not command: {wrong[:5]}")
    # Steady throttle: the car keeps accelerating through the injection (tolerance 0.5 km/h,
    # two steps of DCT_VehicleSpeed).
    v = [m.sig["DCT_VehicleSpeed"] for m in plant]
    p7["speed_kmh"] = (v[0], v[-1]) if v else None
    if v and v[-1] < v[0] - 0.5:
        fail(f"status injection: vehicle speed fell from {v[0]} to {v[-1]} km/h at steady throttle")
    return p7


def table(r: dict) -> str:
    p2, p3, p4, p5, p6 = r["plant_kill"], r["tcu_kill"], r["link"], r["flood"], r.get("inject", {})
    f = lambda v, d=1: "n/a" if v is None else f"{v:.{d}f}"  # noqa: E731
    rows = [
        ("`kill -9` plant (clutch engaged, Force mode)", "1",
         f"TCU commands both clutches Open; TCU_FaultActive=1, TCU_ActiveDtc=0x{DTC_PLANT_LOST:X} while the plant is gone",
         f"Open {f(p2.get('safe_ms'))} ms after the plant's last frame (limit 30 ms); fault flag {f(p2.get('fault_ms'))} ms"),
        ("plant restarted 2 s later", "1",
         "DTC healed (TCU_FaultActive=0) after 3 valid frames; Force mode commanded again",
         f"healed {f(p2.get('heal_ms'))} ms, Force {f(p2.get('force_again_ms'))} ms after the plant's first frame"),
        ("`kill -9` TCU (forces " + "/".join(f"{x:.0f}" for x in p3["forces_before_n"]) + " N)", "1",
         "plant releases both clutches: PLANT_Diag_CommandsLost=1, both ACTn_NormalForce < 50 N",
         f"first ACT_Status with a lower force {f(p3.get('react_ms'))} ms after the TCU's last TCU_ClutchCmd (timeout 25 ms, status every 10 ms); "
         f"both < 50 N at {f(p3.get('released_ms'))} ms; CommandsLost=1 in PLANT_Diag at {f(p3.get('diag_lost_ms'))} ms (100 ms cycle)"),
        ("TCU restarted 2 s later", "1", "CommandsLost back to 0; actuator follows Force commands again",
         f"CommandsLost=0 {f(p3.get('diag_back_ms'))} ms, force tracked {f(p3.get('follow_ms'))} ms after the TCU's first frame"),
        ("`ip link set vcan0 down`, 2 s, `up`", "1",
         "both processes survive (send errors logged), no restart; cyclic frames resume",
         f"first TCU frame {f(p4.get('tcu_resume_ms'))} ms, first plant frame {f(p4.get('plant_resume_ms'))} ms after `ip link set up` started "
         f"(the `ip` exec itself took {f(p4.get('ip_up_ms'))} ms); plant-lost DTC healed {f(p4.get('heal_after_up_ms'))} ms after up"),
    ]
    per = p5["periods"]
    cnt = p5.get("tcu_counters", {})
    sat, exp = p5.get("saturated_after_s", {}), p5.get("log_expected", {})
    rows.append((
        "`cangen vcan0 -g 0 -i` flood (random IDs, DLC, data; SCHED_OTHER nice 19)",
        f"{p5['flood_frames']} frames in {p5['duration_s']:.1f} s ({p5['rate_fps']:.0f}/s)",
        ", ".join(f"{'TCU_Diag' if k == 'TCU_Diag_Unknown' else ''}_{k.split('_')[-1]} +{cnt.get(k)}"
                  + (f" (saturated at 65535 after {sat[k]} s; by then +{exp[k][0]}, of {exp[k][1]} in the log)"
                     if k in sat else f" (of {exp[k][1]} in the log)" if k in exp and k != "TCU_Diag_E2eDropped" else "")
                  for k in ("TCU_Diag_Unknown", "TCU_Diag_Malformed", "TCU_Diag_E2eDropped"))
        + f", _Timeouts +{cnt.get('TCU_Diag_Timeouts')}; "
        f"TCU_FaultActive in {p5['fault_frames']} of {p5['status_frames']} TCU_Status {p5['dtcs']}; "
        f"(gear actual, target) went through {len(p5['gears'])} states, {p5['gears'][0]} to {p5['gears'][-1]}; "
        f"{len(p5['impostors'])} flood frame(s) on DCT_Status passed E2E with gears not the plant's "
        f"{[g for _, g in p5['impostors']]}, GearImplausible raised {p5['gear_dtc_raised']} time(s) after them "
        f"(in {p5['gear_dtc_frames']} TCU_Status); {len(p5['lever_impostors'])} on DRV_Inputs with a lever "
        f"position not the driver's {[g for _, g in p5['lever_impostors']]}, LeverUnconfirmed (not acted on) "
        f"{p5['lever_unconfirmed']} time(s); {len(p5['losses'])} loss(es) of a monitored message detected "
        f"{[(n, f'{ms:.1f} ms without a valid frame') for n, _, ms in p5['losses']]}, "
        f"{p5['unexplained_fault_frames']} TCU_FaultActive without one; SpeedImplausible or TorqueImplausible (not "
        f"acted on) {sum(p5.get('speed_refused', {}).values())} time(s) {p5.get('speed_refused', {})}, each after a "
        f"frame off its neighbours' values; {p5.get('torque_held', 0)} more ENG_Status held for their torque until "
        f"the next confirmed it; ForceImplausible (not acted on) {sum(p5.get('force_refused', {}).values())} time(s) "
        f"{p5.get('force_refused', {})}, each after a frame clamping with the motor short of any kiss point; "
        f"ClampUnconfirmed (in one frame only, not acted on) {sum(p5.get('clamp_held', {}).values())} time(s) "
        f"{p5.get('clamp_held', {})}, each after a frame of its force",
        "; ".join(f"{n} median {v[0]:.2f} ms, max gap {v[1]:.1f} ms" for n, v in per.items())
        + f"; bus-wide silences over 30 ms (VM stalls, every sender): {len(p5['stalls_ms'])}"
        + (f", longest {max(p5['stalls_ms']):.1f} ms" if p5["stalls_ms"] else ""),
    ))
    if p6.get("dropped"):
        for k, what in (("crc", "wrong CRC (counter +1)"), ("repeat", "repeated counter (replay)"),
                        ("jump", "counter jump (+7)")):
            extra = "; the next genuine frame is in sequence (the last valid counter is kept)" if k == "jump" else ""
            dist = ""
            if p6["simulated_per_kind"][k][1] or p6["out_of_order"][k]:
                dist = (f" [{p6['simulated_per_kind'][k][1]} DRV_Inputs timeouts, {p6['out_of_order'][k]} frames out "
                        f"of order: log replay {p6['simulated_per_kind'][k][0]}]")
            rows.append((f"DRV_Inputs with a {what}, between the driver's frames", str(p6["sent"].get(k)),
                         f"dropped: TCU_Diag_E2eDropped +{p6['dropped'][k]} (expected +{p6['expected'][k]}){dist}{extra}",
                         "within the TCU_Diag cycle (100 ms)"))
        rows.append(("all injected frames", str(sum(p6["sent"].values())),
                     f"E2eDropped +{p6['total']} (nominal {3 * N_INJECT}; receiver replayed over the log: {p6['simulated']}, "
                     f"{p6['resyncs']} DRV_Inputs timeouts); gears {p6['gears']}, clutch modes {p6['modes']}; "
                     f"TCU_FaultActive in {p6['fault_frames']} TCU_Status ({p6['unexplained_fault_frames']} without a "
                     f"gap of about 25 ms in the monitored frames before them): {'; '.join(p6['fault_summary']) or 'none'}",
                     "-"))
    p7 = r.get("inject_status", {})
    if p7.get("dropped"):
        for k, what in (("crc", "a wrong CRC (counter +1)"), ("jump", "a counter jump (+7)")):
            rows.append((f"DCT_Status with {what}, claiming 1st and reverse engaged, between the plant's frames",
                         str(p7["sent"].get(k)),
                         f"dropped: TCU_Diag_E2eDropped +{p7['dropped'][k]} (expected +{p7['sent'].get(k)}; log replay "
                         f"{p7['simulated_per_kind'][k][0]}, {p7['simulated_per_kind'][k][1]} DCT_Status timeouts)",
                         "within the TCU_Diag cycle (100 ms)"))
        rows.append(("all forged DCT_Status", str(sum(p7["sent"].values())),
                     f"TCU_FaultActive in {p7['fault_frames']} of {p7['status_frames']} TCU_Status {p7['dtcs']}; TCU gears "
                     f"{p7['gears']}, none but its own shifts; both clutches Open in {p7['both_open_cmds']} TCU_ClutchCmd; "
                     f"the plant's gears {p7['plant_gears']}; vehicle speed {p7['speed_kmh'][0]} -> {p7['speed_kmh'][1]} km/h",
                     "-"))
    out = ["| fault | how many | observed reaction | measured time (one run) | bound tested on every run |",
           "|---|---|---|---|---|"]
    out += [f"| {a} | {b} | {c} | {d} | {reliability_bounds.row_bounds(a)} |" for a, b, c, d in rows]
    return "\n".join(out)


@pytest.fixture(scope="module")
def result():
    for attempt in range(1, ATTEMPTS + 1):
        run_campaign(OUT)
        c = load(OUT)
        r = analyse(c)
        r["inject_status"] = analyse_status_injection(c, r)
        text = table(r)
        print(f"--- attempt {attempt} of {ATTEMPTS}\n{text}")
        for k in ("plant_kill", "tcu_kill", "link", "flood", "inject", "inject_status"):
            print(k, r.get(k))
        print("failures:", r["failures"], "period failures:", r["period_failures"])
        (OUT / "reliability.md").write_text(text + "\n")
        # Run again only when the flood's period criteria were all that failed and the
        # stall probe (tests/stall_evidence.py, no part of the product) saw the VM stall
        # within the flood's judged window.
        # Each failing gap must be explained by a stall that overlapped it and lasted the
        # gap less one cycle (stall_evidence.explains_gap); a median off its cycle never is.
        probe = stall_evidence.read(OUT / "faults.probe")
        t0, t1 = r.get("flood_window", (None, None))
        gaps = r["gap_failures"]
        explained = [g for g in gaps if stall_evidence.explains_gap(probe, g[1], g[2], g[3])]
        evidence = probe.summary(t0, t1) + (f"; {len(explained)} of {len(gaps)} failing gaps explained by a stall"
                                            if gaps else "")
        retry = (not r["failures"] and bool(r["period_failures"]) and not r["median_failures"]
                 and bool(gaps) and len(explained) == len(gaps) and attempt < ATTEMPTS)
        failed = bool(r["failures"] or r["period_failures"])
        print(f"attempt {attempt} of {ATTEMPTS}: {'FAILED' if failed else 'passed'}; {evidence}; "
              f"{'running again' if retry else 'final'}")
        if not retry:
            return r
        stall_evidence.record_retry("tests/test_faults_vcan.py", attempt, evidence)
    raise AssertionError("unreachable")


@pytest.mark.vcan
def test_plant_kill_safe_state_within_three_cycles_and_recovery(result):
    fs = [f for f in result["failures"] if f.startswith("plant")]
    assert not fs, fs
    assert result["plant_kill"]["safe_ms"] <= 30.0


@pytest.mark.vcan
def test_tcu_kill_plant_releases_both_clutches(result):
    fs = [f for f in result["failures"] if f.startswith("TCU")]
    assert not fs, fs
    assert result["tcu_kill"]["released_ms"] <= 225.0


@pytest.mark.vcan
def test_link_down_up_both_survive_and_resume(result):
    fs = [f for f in result["failures"] if f.startswith("link")]
    assert not fs, fs


@pytest.mark.vcan
def test_flood_periods_and_counters(result):
    fs = [f for f in result["failures"] if f.startswith("flood")]
    assert not fs, fs
    assert not result["period_failures"], result["period_failures"]


@pytest.mark.vcan
def test_injected_e2e_errors_dropped_and_counted(result):
    fs = [f for f in result["failures"] if f.startswith("injection")]
    assert not fs, fs
    i = result["inject"]
    if not i["resyncs"] and not any(i["out_of_order"].values()):
        # One drop per injected frame (crc, repeat, jump): E2E_P01Check keeps the last
        # valid counter after a jump, so the genuine frame after it is not dropped.
        assert i["total"] == 3 * N_INJECT
    assert abs(i["total"] - i["simulated"]) <= i["resyncs"]


@pytest.mark.vcan
def test_flood_changes_the_tcu_gears_only_through_its_own_shifts(result):
    fs = [f for f in result["failures"] if f.startswith("flood: the TCU's gear")]
    assert not fs, fs
    f = result["flood"]
    assert f["foreign_gear_changes"] == [], f["gear_changes"]
    # GearImplausible only right after a flood frame that E2E cannot tell from the plant's
    assert f["gear_dtc_unexplained"] == [], (f["gear_dtc_frames"], f["impostors"])


@pytest.mark.vcan
def test_forged_status_frames_dropped_counted_and_not_noticed(result):
    fs = [f for f in result["failures"] if f.startswith("status injection")]
    assert not fs, fs
    p = result["inject_status"]
    assert p["sent"] == {"crc": N_INJECT, "jump": N_INJECT}
    for k in ("crc", "jump"):
        sim, resyncs = p["simulated_per_kind"][k]
        if not resyncs and not p["out_of_order"][k]:
            # One drop per forged frame: WRONGCRC, or WRONGSEQUENCE with the genuine
            # frame after it in sequence again.
            assert p["dropped"][k] == N_INJECT
        assert abs(p["dropped"][k] - sim) <= resyncs
    assert p["both_open_cmds"] == 0 and p["foreign_gear_changes"] == []


@pytest.mark.vcan
def test_readme_table_has_this_runs_rows_and_bounds(result):
    """The README's table is a run of this campaign: the same rows in the same order, the same
    counts where they are exact (every row but the flood's), and the bounds this run was held to.
    Its measured times are one run's; this run's are held to the same bounds."""
    readme = reliability_bounds.parse_table(reliability_bounds.readme_table((REPO / "README.md").read_text()))
    fresh = reliability_bounds.parse_table((OUT / "reliability.md").read_text())
    key = reliability_bounds.row_key
    assert [key(r[0]) for r in readme] == [key(r[0]) for r in fresh]
    for a, b in zip(readme, fresh):
        assert a[4] == b[4], (a[0], a[4], b[4])
        if not key(a[0]).startswith("`cangen"):
            assert a[1] == b[1], (a[0], a[1], b[1])
