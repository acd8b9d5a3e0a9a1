"""dct-replay: play a scenario file onto the bus as the DRIVER node, record the bus, check it.

    dct-replay SCENARIO [--interface socketcan] [--channel vcan0] [--log OUT.log] [--report]

What it does, in order:
  1. loads the DBC and the scenario (a bad file is one line naming file:line: field, exit 2);
  2. opens one bus for sending and a second one for recording, so the
     recording sees our own frames the way candump would (kernel loopback on
     socketcan, the other instances on python-can's virtual bus), with their
     kernel receive timestamps;
  3. sends DRV_Inputs at its DBC cycle time (GenMsgCycleTime) with the scenario's
     values at each slot and correct E2E checksum and alive counter, prints a
     progress line once per second on stderr (rewritten in place on a tty);
  4. at the end sends the values with throttle 0 and no shift request (as
     dct-drive does), stops, and writes every recorded frame as a candump -l log;
  5. evaluates the scenario's expectations on the recording from t = 0 up to
     the final frame (after it the TCU reacts to the lifted foot, and 25 ms
     later rightly to losing the driver, DTC 0xC140), prints a summary, exit 1
     when one fails.

Sender: the kernel's broadcast manager on socketcan (the default, --sender auto),
else our deadline loop (--sender deadline forces it).
The BCM variant hands the kernel 15 copies of DRV_Inputs, one per alive counter
value 0..14, to cycle through; a change of the inputs rewrites all 15 with
TX_SETUP without SETTIMER/STARTTIMER/TX_RESET_MULTI_IDX, so the kernel keeps its
timer phase and its position in the list and the counter runs on without a jump
(python-can's modify_data would restart the timer and send an extra frame at
once).  Measured in the emulated VM (tools/with-vcan0 with DCT_VM_ICOUNT=shift=0,sleep=on,
2 vCPUs, fresh plant and tcu, tools/scenarios/run-on-vcan.sh, paper_upshift.yaml,
10 s; DRV_Inputs periods from the recording, 2026-12-12):

  deadline loop: 1001 frames, median 10.01 ms, mean 9.99 ms, max gap 13.5 ms
                 (another run: median 10.02, max gap 20.2 ms, 1 slot skipped);
  BCM:           986 frames, median 10.09 ms, mean 10.15 ms (+1.5 %), max gap 15.3 ms;
  both: 0 E2E errors, 0 counter jumps (so the 15-frame update keeps continuity),
  6/6 expectations passed.

The BCM re-arms its hrtimer from the time it fired (``ktime_get() + ival`` in
bcm.c), so every wake-up latency adds to the period: under TCG 0.15 ms a cycle here
(dct-drive's earlier measurement under more load: 4 %), 15 frames fewer in
10 s, a drift that accumulates and that the period checks (5 %) may flag.  Our loop sleeps to
absolute deadlines, so its mean period is exact and lateness never accumulates;
its cost is an occasional late frame when Python is descheduled.  Hence the
deadline loop is the default everywhere and BCM an option (on real hardware
its latency is microseconds and it frees the frames from Python's scheduling).

Measured again once the VM's guest clock counted instructions and skipped idle time
(tools/with-vcan0's default icount shift=0,sleep=off, 2026-12-12): BCM 1001 frames in
10 s, median 10.00 ms, mean 10.01 ms, max gap 10.24 ms, 0 counter jumps (paper_upshift;
kickdown: 2000 frames, max gap 10.21 ms). The drift was the emulator's wake-up latency,
not the BCM's, so the BCM is now the default on socketcan, as a real bench would use it.

Exit status: 0 all expectations passed; 1 an expectation failed or frames could
not be sent; 2 bad usage, a bad scenario file, the DBC or the bus could not be opened.
"""

from __future__ import annotations

import argparse
import socket
import struct
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Callable, Sequence

from . import analysis, candump, dbc_path, default_channel, e2e, load_db_or_exit
from .drive import MESSAGE, E2ESender, Stats, _Stop, deadline_loop, open_bus, stop_on_signals
from .scenario import Outcome, Scenario, ScenarioError, evaluate, load

PROG = "dct-replay"


# --------------------------------------------------------------------------- recording


class Recorder:
    """Receives every frame of a bus in a thread, as candump.Frame, in arrival order.

    Why not ``can.Notifier`` with a ``can.Listener`` (python-can 4.6.1): on a receive
    error its thread either goes on calling ``recv`` (when a listener's ``on_error``
    handled it: on a socket whose interface is gone every call fails at once, a busy
    loop) or dies with an unhandled-exception traceback, and a listener cannot stop it
    (``Notifier.stop`` joins its own thread).  This loop ends cleanly at the first
    error and the summary reports it (``error``).
    """

    def __init__(self, bus: Any, channel: str) -> None:
        self.bus, self.channel = bus, channel
        self.frames: list[candump.Frame] = []
        self.latest: dict[int, bytes] = {}  # last data per id, for the progress line
        self.error: str = ""
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="dct-replay-recorder", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)

    def _run(self) -> None:
        import can

        while not self._stop.is_set():
            try:
                msg = self.bus.recv(timeout=0.05)
            except (can.CanError, OSError) as exc:
                self.error = str(exc)  # reported in the summary; recording ends
                return
            if msg is None or msg.is_error_frame or msg.is_remote_frame:
                continue
            data = bytes(msg.data)
            self.frames.append(candump.Frame(msg.timestamp, msg.channel or self.channel, msg.arbitration_id,
                                             msg.is_extended_id, data, bool(msg.is_fd)))
            self.latest[msg.arbitration_id] = data


# --------------------------------------------------------------------------- BCM


def bcm_frames(helper: E2ESender, can_id: int, values: dict[str, Any]) -> bytes:
    """The 15 struct can_frame of a BCM list: frame i carries alive counter i and its CRC."""
    out = bytearray()
    for counter in range(e2e.COUNTER_MAX + 1):
        data = helper.encode(values, counter).ljust(8, b"\0")
        out += struct.pack("=IB3x8s", can_id, helper.msg.length, data)
    return bytes(out)


class BcmSender:
    """DRV_Inputs cycled by the kernel's broadcast manager: 15 frames, one per alive counter value.

    ``update`` rewrites the 15 frames without touching the timer or the list
    position (see the module docstring), so the counter never jumps.
    """

    def __init__(self, channel: str, db: Any, period: float, message: str = MESSAGE) -> None:
        self.helper = E2ESender(None, db, Stats(), message)  # encoding only, never sends
        self.msg = self.helper.msg
        self.period = period
        self.updates = 0
        self.sock = socket.socket(socket.AF_CAN, socket.SOCK_DGRAM, socket.CAN_BCM)
        try:
            self.sock.connect((channel,))
        except OSError:
            self.sock.close()
            raise
        self.can_id = self.msg.frame_id | (socket.CAN_EFF_FLAG if self.msg.is_extended_frame else 0)

    def _frames(self, values: dict[str, Any]) -> bytes:
        return bcm_frames(self.helper, self.can_id, values)

    def _setup(self, values: dict[str, Any], flags: int) -> None:
        sec = int(self.period)
        usec = int(round((self.period - sec) * 1e6))
        head = struct.pack("@3I4l2I0q", socket.CAN_BCM_TX_SETUP, flags, 0, 0, 0, sec, usec,
                           self.can_id, e2e.COUNTER_MAX + 1)
        self.sock.send(head + self._frames(values))

    def start(self, values: dict[str, Any]) -> None:
        # STARTTIMER sends frame 0 at once (TX_ANNOUNCE is implied), then one per period.
        self._setup(values, socket.CAN_BCM_SETTIMER | socket.CAN_BCM_STARTTIMER)

    def update(self, values: dict[str, Any]) -> None:
        self._setup(values, 0)
        self.updates += 1

    def stop(self) -> None:
        head = struct.pack("@3I4l2I0q", socket.CAN_BCM_TX_DELETE, 0, 0, 0, 0, 0, 0, self.can_id, 0)
        try:
            self.sock.send(head)
        finally:
            self.sock.close()


# --------------------------------------------------------------------------- progress


class Progress:
    """One status line per second on ``stream``; rewritten in place when it is a tty."""

    def __init__(self, db: Any, sc: Scenario, rec: Recorder | None, stream: IO[str] | None) -> None:
        self.db, self.sc, self.rec, self.stream = db, sc, rec, stream
        self.tty = bool(stream is not None and stream.isatty())
        self.next_t = 0.0
        self.shown = False
        self.ids = {name: db.get_message_by_name(name) for name in ("TCU_Status", "DCT_Status", "ENG_Status")}

    def _decode(self, name: str) -> dict[str, Any] | None:
        msg = self.ids[name]
        data = self.rec.latest.get(msg.frame_id) if self.rec else None
        if data is None or len(data) != msg.length:
            return None
        try:
            return msg.decode(data, decode_choices=True)
        except (ValueError, KeyError):
            return None

    def line(self, t: float, values: dict[str, Any]) -> str:
        out = (f"t {t:5.1f}/{self.sc.duration:g} s  {values['DRV_Selector']}  thr {values['DRV_ThrottlePedal']:5.1f} %  "
               f"brk {values['DRV_BrakePedal']:5.1f} %  grade {values['DRV_RoadGrade']:+5.1f} %")
        st, dct, eng = self._decode("TCU_Status"), self._decode("DCT_Status"), self._decode("ENG_Status")
        if st:
            out += f"  | gear {st['TCU_GearActual']}->{st['TCU_GearTarget']} {st['TCU_ShiftPhase']}"
            out += "  FAULT" if st["TCU_FaultActive"] else ""
        if dct:
            out += f"  {dct['DCT_VehicleSpeed']:5.1f} km/h"
        if eng:
            out += f"  {eng['ENG_Speed']:5.0f} rpm"
        if self.rec:
            out += f"  | {len(self.rec.frames)} frames"
        return out

    def tick(self, t: float, values: dict[str, Any]) -> None:
        if self.stream is None or t + 1e-9 < self.next_t:
            return
        self.next_t = t - (t % 1.0) + 1.0
        text = self.line(t, values)
        if self.tty:
            self.stream.write("\r" + text + "\x1b[K")
        else:
            self.stream.write(text + "\n")
        self.stream.flush()
        self.shown = True

    def done(self) -> None:
        if self.tty and self.shown:
            self.stream.write("\n")
            self.stream.flush()


# --------------------------------------------------------------------------- the replay


@dataclass
class Result:
    """What a replay did: the sender's statistics, the recording, the expectations' outcomes."""

    stats: Stats
    sender: str
    frames: list[candump.Frame] = field(default_factory=list)
    evaluated: list[candump.Frame] = field(default_factory=list)
    outcomes: list[Outcome] = field(default_factory=list)
    drv: dict[str, Any] = field(default_factory=dict)
    recorder_error: str = ""
    stopped_by: str = ""

    @property
    def passed(self) -> bool:
        return all(o.passed for o in self.outcomes)


def final_values(sc: Scenario, t: float) -> dict[str, Any]:
    """What the driver leaves on the bus at the end: the scenario's state, foot off, no request."""
    values = sc.signals(t)
    values["DRV_ThrottlePedal"] = 0.0
    values["DRV_ShiftRequest"] = "None"
    return values


def play(sc: Scenario, db: Any, send: Callable[[dict[str, Any]], None], stats: Stats, late_s: float,
         stop: _Stop, progress: Progress | None = None, on_change: bool = False,
         clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep,
         last_sent: dict[str, Any] | None = None) -> float:
    """Run the scenario's timeline: ``send(values)`` at every DRV_Inputs slot (or only on changes
    with ``on_change``, for the BCM; ``last_sent`` is what is on the bus already), then the final
    values.  Returns the scenario time reached."""
    period = db.get_message_by_name(MESSAGE).cycle_time / 1000.0
    last: list[dict[str, Any] | None] = [last_sent]
    reached = [0.0]

    def tick(t: float) -> None:
        values = sc.signals(t)
        if not on_change or values != last[0]:
            send(values)
        last[0] = values
        reached[0] = t
        if progress is not None:
            progress.tick(t, values)

    deadline_loop(period, sc.duration, tick, stats, late_s, stop, clock, sleep)
    send(final_values(sc, reached[0] + period))
    return reached[0]


def lead_in(sc: Scenario, rec: Recorder, db: Any, send: Callable[[dict[str, Any]], None], stats: Stats,
            late_s: float, stop: _Stop, timeout: float, quiet_frames: int = 20) -> bool:
    """Send the scenario's start values until the TCU is up and fault-free; False on timeout.

    Why: nodes started before the driver raise "driver inputs lost" (and a TCU
    started before the plant "plant status lost"); the scenario must begin
    once those have healed, or every run fails ``no_tcu_fault`` at t = 0.
    "Up" means ``quiet_frames`` TCU_Status frames in a row with TCU_FaultActive 0.
    """
    msg = db.get_message_by_name("TCU_Status")
    start = sc.signals(0.0)
    ready = _Stop()
    seen = [0, 0]  # frames inspected, fault-free run length

    def tick(_t: float) -> None:
        send(start)
        frames = rec.frames
        for f in frames[seen[0]:len(frames)]:
            if f.arbitration_id == msg.frame_id and len(f.data) == msg.length:
                fault = msg.decode(f.data, decode_choices=False)["TCU_FaultActive"]
                seen[1] = 0 if fault else seen[1] + 1
        seen[0] = len(frames)
        if seen[1] >= quiet_frames or stop.requested:
            ready.requested = True

    period = db.get_message_by_name(MESSAGE).cycle_time / 1000.0
    deadline_loop(period, timeout, tick, stats, late_s, ready)
    return seen[1] >= quiet_frames


def drv_check(db: Any, frames: Sequence[candump.Frame]) -> dict[str, Any]:
    """Our own DRV_Inputs as recorded: count, E2E errors, counter jumps, period statistics."""
    msg = db.get_message_by_name(MESSAGE)
    mine = sorted((f for f in frames if f.arbitration_id == msg.frame_id and f.is_extended == msg.is_extended_frame),
                  key=lambda f: f.timestamp)
    crc_errors = jumps = 0
    prev = None
    for f in mine:
        if not e2e.check(db, MESSAGE, f.data):
            crc_errors += 1
            continue
        ctr = e2e.alive_counter(db, MESSAGE, f.data)
        if prev is not None and ctr != e2e.next_counter(prev):
            jumps += 1
        prev = ctr
    ps = analysis.period_stats((f.timestamp for f in mine), min_frames=2)
    ms = lambda v: None if v is None else v * 1e3  # noqa: E731
    out: dict[str, Any] = {"frames": len(mine), "crc_errors": crc_errors, "counter_jumps": jumps,
                           "median_ms": ms(ps.median), "mean_ms": ms(ps.mean), "max_gap_ms": ms(ps.max_gap)}
    return out


def evaluation_window(db: Any, frames: Sequence[candump.Frame], start_wall: float | None = None) -> tuple[list[candump.Frame], float | None]:
    """(frames from the scenario's t = 0 up to, not including, the final DRV_Inputs frame; t0).

    ``start_wall``: time.time() just before the scenario's first slot (real time).
    It is t = 0: the scenario's values change on that clock, and the frames that
    carry a change go out at the sender's next slot, never before.  With the
    kernel's broadcast manager those slots keep the timer's phase from the lead-in,
    unrelated to ``start_wall``, so t = 0 at the first frame after it would put
    the frame of a change at 4 s up to one cycle before t = 4 s (seen on vcan0: a
    paddle shift asked for at 4 s starting at 3.999 s).  Frames stamped before it
    are the lead-in's (socketcan and the virtual bus both stamp frames with the
    wall clock).  Without it (lockstep, a log): the first DRV_Inputs frame.
    See the module docstring, step 5.
    """
    msg = db.get_message_by_name(MESSAGE)
    drv = [f.timestamp for f in frames if f.arbitration_id == msg.frame_id and f.is_extended == msg.is_extended_frame]
    if not drv:
        return list(frames), None
    t0 = start_wall if start_wall is not None and any(t >= start_wall for t in drv) else drv[0]
    end = max(drv)  # the final frame (foot off): what the nodes do after it is not the scenario's
    return [f for f in frames if t0 <= f.timestamp < end], t0


class NoTcu(Exception):
    """The lead-in timed out: no fault-free TCU on the bus."""


def replay(sc: Scenario, db: Any, tx_bus: Any, rx_bus: Any, channel: str, sender: str = "deadline",
           late_s: float = 0.002, stop: _Stop | None = None, progress_stream: IO[str] | None = None,
           settle: float = 0.05, wait_tcu: float = 0.0) -> Result:
    """Play, record and evaluate one scenario (buses are opened and closed by the caller).

    ``wait_tcu`` > 0: first a lead-in (see ``lead_in``) of at most that many
    seconds; raises NoTcu when it times out.  The lead-in's frames are not part
    of ``Result.frames`` (the log starts at the scenario's t = 0).
    """
    from . import report

    stop = stop or _Stop()
    stats = Stats()
    rec = Recorder(rx_bus, channel)
    rec.start()
    time.sleep(0.02)  # let the recorder block in recv before our first frame goes out
    progress = Progress(db, sc, rec, progress_stream)
    period = db.get_message_by_name(MESSAGE).cycle_time / 1000.0
    try:
        if sender == "bcm":
            bcm = BcmSender(channel, db, period)
            started = [False]

            def send(values: dict[str, Any]) -> None:
                try:
                    if started[0]:
                        bcm.update(values)
                    else:
                        bcm.start(values)
                        started[0] = True
                except OSError as exc:
                    stats.send_errors += 1
                    stats.last_error = str(exc)

            try:
                if wait_tcu > 0 and not lead_in(sc, rec, db, send, stats, late_s, stop, wait_tcu):
                    raise NoTcu()
                start_wall = time.time()
                play(sc, db, send, stats, late_s, stop, progress, on_change=True,
                     last_sent=sc.signals(0.0) if started[0] else None)
                time.sleep(1.5 * period)  # let the final values go out at least once
            finally:
                bcm.stop()
        else:
            e2s = E2ESender(tx_bus, db, stats)
            if wait_tcu > 0 and not lead_in(sc, rec, db, e2s.send, stats, late_s, stop, wait_tcu):
                raise NoTcu()
            lead = stats.sent
            start_wall = time.time()
            play(sc, db, e2s.send, stats, late_s, stop, progress)
            stats.sent -= lead
        time.sleep(settle)
    finally:
        rec.stop()
        progress.done()
    res = Result(stats, sender, recorder_error=rec.error, stopped_by=stop.signame)
    # In time order, as candump writes a log: on python-can's virtual bus a frame is stamped
    # in its sender's thread before it is queued, so two senders' frames can arrive a thread
    # switch (5 ms, more on a loaded machine) out of order. Kernel timestamps are in order.
    frames = sorted(rec.frames, key=lambda f: f.timestamp)
    res.evaluated, t0 = evaluation_window(db, frames, start_wall)
    res.frames = [f for f in frames if t0 is None or f.timestamp >= t0]
    res.drv = drv_check(db, res.frames)
    if sender == "bcm":
        stats.sent = res.drv["frames"]
    res.outcomes = evaluate(sc.expectations, report.analyse(db, res.evaluated, t0=t0))
    return res


def summary(sc: Scenario, res: Result, log: str | None) -> list[str]:
    s, d = res.stats, res.drv
    how = {"deadline": "deadline loop", "bcm": "kernel BCM", "lockstep": "lockstep time"}.get(res.sender, res.sender)
    lines = [
        f"{PROG}: {sc.name}: {s.sent} DRV_Inputs frames sent ({how}; {s.late} late slots, max lateness "
        f"{s.max_late * 1e3:.2f} ms, {s.skipped} skipped, {s.send_errors} send errors"
        + (f", last: {s.last_error}" if s.last_error else "") + ")",
        f"{PROG}: recorded {len(res.frames)} frames" + (f" -> {log}" if log else "")
        + f"; DRV_Inputs in the recording: {d['frames']} frames, median period {_ms(d['median_ms'])}, mean {_ms(d['mean_ms'])}, "
        f"max gap {_ms(d['max_gap_ms'])}, {d['crc_errors']} E2E errors, {d['counter_jumps']} counter jumps",
    ]
    if res.recorder_error:
        lines.append(f"{PROG}: warning: recording stopped early: {res.recorder_error}")
    if res.stopped_by:
        lines.append(f"{PROG}: stopped by {res.stopped_by} before the scenario's end")
    lines.extend(o.line() for o in res.outcomes)
    n_ok = sum(o.passed for o in res.outcomes)
    lines.append(f"{PROG}: {sc.name}: {n_ok}/{len(res.outcomes)} expectations passed"
                 + ("" if res.passed else f", {len(res.outcomes) - n_ok} FAILED"))
    return lines


def _ms(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f} ms"


def build_parser() -> argparse.ArgumentParser:
    from .lockstep import BATCH

    p = argparse.ArgumentParser(
        prog=PROG,
        description=f"Replay a scenario file as {MESSAGE} (E2E protected, at its DBC cycle time), record the bus "
                    "to a candump log and check the scenario's expectations on it.",
        epilog="Exit status: 0 all expectations passed, 1 an expectation failed or frames could not be sent, "
               "2 bad usage, a bad scenario, or the DBC or bus could not be opened.",
    )
    p.add_argument("scenario", help="scenario file (YAML, see tools/scenarios/README.md)")
    p.add_argument("--interface", default="socketcan", help="python-can interface (default: %(default)s; 'virtual' for a dry run)")
    p.add_argument("--channel", default=None,
                   help="python-can channel (default: vcan0; for udp_multicast 239.74.163.2, python-can's IPv4 group)")
    p.add_argument("--log", metavar="OUT.log", default=None, help="write every recorded frame here, candump -l format")
    p.add_argument("--report", action="store_true", help="print the dct-report of the recording at the end")
    p.add_argument("--png", metavar="OUT.png", default=None, help="also write the dct-report plot of the recording")
    p.add_argument("--dbc", default=None, help=f"CAN matrix (default: $DCT_DBC, else {dbc_path(None)})")
    p.add_argument("--sender", choices=("auto", "deadline", "bcm"), default="auto",
                   help="who times the frames: the kernel's broadcast manager (bcm, socketcan only) or our "
                        "deadline loop; auto (default): bcm on socketcan, else deadline (see the module docstring "
                        "for the measurements)")
    p.add_argument("--late-ms", type=float, default=2.0, metavar="MS",
                   help="a slot served more than this after its deadline counts as late (default: %(default)s)")
    p.add_argument("--wait-tcu", type=float, default=0.0, metavar="S",
                   help="before t = 0, hold the scenario's start values until the TCU reports 20 fault-free "
                        "TCU_Status frames in a row, for at most S s (default: 0, start at once)")
    p.add_argument("--check", action="store_true", help="only validate the scenario file, send nothing")
    p.add_argument("--clock", choices=("realtime", "lockstep"), default="realtime",
                   help="realtime (default): DRV_Inputs on the wall clock; lockstep: this script is the clock of "
                        "tcu and plant started with --clock lockstep (SIM_Step frames, virtual timestamps in the "
                        "log, the same frames on every run; see dct_tools/lockstep.py)")
    p.add_argument("--step-ms", type=float, default=10.0, metavar="MS",
                   help="lockstep: the step, a divisor of every cycle time (default: %(default)s)")
    p.add_argument("--ack-timeout", type=float, default=5.0, metavar="S",
                   help="lockstep: how long to wait for a node's acknowledgement of a step (default: %(default)s)")
    p.add_argument("--batch", type=int, default=None, metavar="STEPS",
                   help="lockstep: steps sent at once, without a round trip through this script per step; the "
                        "log is the same for any value. 1 if another process sends on the driver's side of the "
                        "bus (a diagnostic tester): its frames are tagged with the step they arrive in, a race "
                        f"in a batch (default: {BATCH}; see dct_tools/lockstep.py for the figures)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.channel is None:
        args.channel = default_channel(args.interface)
    db = load_db_or_exit(args.dbc, PROG)
    try:
        sc = load(args.scenario, db)
    except ScenarioError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    if args.check:
        print(f"{PROG}: {args.scenario}: ok ({sc.name}, {sc.duration:g} s, {len(sc.expectations)} expectations)")
        return 0
    if args.clock == "lockstep":
        return main_lockstep(args, db, sc)
    if args.sender == "auto":
        args.sender = "bcm" if args.interface == "socketcan" else "deadline"
    if args.sender == "bcm" and args.interface != "socketcan":
        print(f"{PROG}: --sender bcm needs --interface socketcan, not {args.interface}", file=sys.stderr)
        return 2
    # The BCM sends through the kernel itself: one bus, to record.
    opened = []
    for _ in range(1 if args.sender == "bcm" else 2):
        bus = open_bus(PROG, args.interface, args.channel)
        if bus is None:
            for b in opened:
                b.shutdown()
            return 2
        opened.append(bus)
    tx, rx = (None, opened[0]) if args.sender == "bcm" else opened
    # The recorder thread must not keep the sender waiting for the GIL for long.
    sys.setswitchinterval(0.0005)
    try:
        with stop_on_signals() as stop:
            res = replay(sc, db, tx, rx, args.channel, args.sender, args.late_ms / 1000.0, stop, sys.stderr,
                         wait_tcu=args.wait_tcu)
    except NoTcu:
        print(f"{PROG}: no fault-free TCU_Status on {args.channel} within --wait-tcu {args.wait_tcu:g} s", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"{PROG}: {args.sender} sender on {args.channel}: {exc}", file=sys.stderr)
        return 2
    finally:
        for b in opened:
            b.shutdown()
    return finish(args, db, sc, res, title=f"{sc.name} ({Path(args.scenario).name})")


def finish(args: argparse.Namespace, db: Any, sc: Scenario, res: Result, title: str,
           extra: Sequence[str] = ()) -> int:
    """The end of a replay in either clock: the log, the summary (and ``extra`` lines),
    the report and the plot when asked for; the exit status."""
    from . import report

    if args.log:
        try:
            candump.write_log(args.log, res.frames)
        except OSError as exc:
            print(f"{PROG}: cannot write {args.log}: {exc.strerror or exc}", file=sys.stderr)
            return 2
    print("\n".join([*summary(sc, res, args.log), *extra]))
    if args.report or args.png:
        a = report.analyse(db, res.frames)
        if args.report:
            print(report.render(a))
        if args.png:
            try:
                report.plot(a, args.png, title=title)
            except OSError as exc:
                print(f"{PROG}: cannot write {args.png}: {exc.strerror or exc}", file=sys.stderr)
                return 2
    return 0 if res.passed and not res.stats.send_errors else 1


def lockstep_result(db: Any, sc: Scenario, frames: list[candump.Frame], stats: Stats | None = None) -> Result:
    """A lockstep run's frames (virtual time, no lead-in) judged against the scenario's
    expectations: what dct-replay --clock lockstep reports, and what a test reads back
    from a lockstep log written by dct_tools.lockstep_many."""
    from . import report

    res = Result(stats or Stats(), "lockstep", frames=list(frames))
    res.evaluated, t0 = evaluation_window(db, res.frames)
    res.drv = drv_check(db, res.frames)
    res.outcomes = evaluate(sc.expectations, report.analyse(db, res.evaluated, t0=t0))
    return res


def main_lockstep(args: argparse.Namespace, db: Any, sc: Scenario) -> int:
    """dct-replay --clock lockstep: one bus, no lead-in, virtual time."""
    import can

    from . import lockstep

    if not 0 < args.step_ms <= 65.535:
        print(f"{PROG}: --step-ms must be in (0, 65.535], got {args.step_ms:g}", file=sys.stderr)
        return 2
    batch = lockstep.BATCH if args.batch is None else args.batch
    if batch < 1:
        print(f"{PROG}: --batch must be at least 1 step, got {batch}", file=sys.stderr)
        return 2
    bus = open_bus(PROG, args.interface, args.channel)
    if bus is None:
        return 2
    try:
        with stop_on_signals() as stop:
            frames, stats, wall = lockstep.run(db, bus, args.channel, sc.duration, sc.signals,
                                               lambda t: final_values(sc, t), args.step_ms / 1000.0, stop,
                                               args.ack_timeout, sys.stderr, batch)
    except ValueError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    except lockstep.LockstepError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 1
    except (can.CanError, OSError) as exc:
        print(f"{PROG}: lockstep on {args.channel}: {exc}", file=sys.stderr)
        return 1
    finally:
        bus.shutdown()
    res = lockstep_result(db, sc, frames, stats)
    res.stopped_by = stop.signame
    speed = (f"{PROG}: lockstep: {sc.duration:g} s of virtual time in {wall:.2f} s of wall time "
             f"({sc.duration / wall if wall else float('inf'):.1f}x real time), {len(frames)} frames, "
             f"{stats.reordered} of them after their sender's acknowledgement"
             + (f", {stats.uncounted} not counted by one" if stats.uncounted else ""))
    return finish(args, db, sc, res, title=f"{sc.name} ({Path(args.scenario).name}, lockstep)", extra=[speed])


if __name__ == "__main__":
    sys.exit(main())
