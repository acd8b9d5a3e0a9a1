"""dct-monitor: a live view of the shift on any bus python-can opens (vcan0, can0,
udp_multicast), in the terminal.

It shows gear actual and target, the shift phase and a timeline of the last shifts
with each phase's duration; engine, input-shaft and vehicle speeds; both clutches'
force target and actual as sparklines; the E2E, malformed and timeout counters and
the active DTC; and every DBC message's measured period against its cycle, flagging
the late ones. Every layout, name and cycle time comes from the DBC (cantools).

Why split in two: ``View`` is fed (time, frame) pairs and renders lines, with no bus
and no terminal, so it is tested from frames; ``main`` only moves frames from the bus
into it and its lines onto the screen (curses). q or Ctrl-C quit cleanly.

    dct-monitor --interface udp_multicast --channel 239.74.163.2
    dct-monitor --channel vcan0
"""

from __future__ import annotations

import argparse
import curses
import statistics
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import can

from . import dbc_path, default_channel, load_db_or_exit

SPARKS = " ▁▂▃▄▅▆▇█"
#: A message is late when its last gap, or the time since it, exceeds this many cycles.
LATE_CYCLES = 1.5


@dataclass
class Shift:
    """One shift as the TCU reported it: gears and each phase's start [s]."""

    start: float
    from_gear: str
    to_gear: str
    phases: list[tuple[str, float]] = field(default_factory=list)
    end: float | None = None

    def line(self) -> str:
        parts = []
        for k, (name, t0) in enumerate(self.phases):
            t1 = self.phases[k + 1][1] if k + 1 < len(self.phases) else self.end
            parts.append(f"{name} {((t1 - t0) * 1000):.0f} ms" if t1 is not None else f"{name} ...")
        return f"{self.start:8.2f} s  {self.from_gear} -> {self.to_gear}: " + ", ".join(parts)


class View:
    """The monitor's state, fed with frames; renders itself as lines of text."""

    def __init__(self, db: Any, spark_len: int = 40, shifts_kept: int = 5):
        self.db = db
        self.by_id = {m.frame_id: m for m in db.messages}
        self.signals: dict[str, dict[str, Any]] = {}
        # The cyclic messages in frame-ID order, with their DBC cycles [ms].
        self.cycle_ms = {m.name: m.cycle_time for m in sorted(db.messages, key=lambda m: m.frame_id) if m.cycle_time}
        self.gaps: dict[str, deque[float]] = {name: deque(maxlen=100) for name in self.cycle_ms}
        self.last_seen: dict[str, float] = {}
        self.counts: dict[str, int] = {}
        self.unknown = 0
        self.shifts: deque[Shift] = deque(maxlen=shifts_kept)
        self.phase = "Idle"
        self.spark: dict[str, deque[float]] = {k: deque(maxlen=spark_len) for k in ("c1_target", "c1_actual", "c2_target", "c2_actual")}
        self.t0: float | None = None

    def feed(self, t: float, arbitration_id: int, data: bytes) -> None:
        m = self.by_id.get(arbitration_id)
        if m is None:
            self.unknown += 1
            return
        if self.t0 is None:
            self.t0 = t
        try:
            sig = m.decode(data, decode_choices=True)
        except Exception:  # a frame the DBC cannot decode is counted, not fatal
            self.unknown += 1
            return
        prev = self.last_seen.get(m.name)
        if prev is not None and m.name in self.gaps:
            self.gaps[m.name].append(t - prev)
        self.last_seen[m.name] = t
        self.counts[m.name] = self.counts.get(m.name, 0) + 1
        self.signals[m.name] = sig
        if m.name == "TCU_Status":
            self._track_shift(t - self.t0, sig)

    def _track_shift(self, t: float, sig: dict[str, Any]) -> None:
        phase = str(sig["TCU_ShiftPhase"])
        if phase == self.phase:
            return
        if self.phase == "Idle":
            self.shifts.append(Shift(t, _gear(sig["TCU_GearActual"]), _gear(sig["TCU_GearTarget"])))
        if self.shifts and self.shifts[-1].end is None:
            if phase == "Idle":
                self.shifts[-1].end = t
            else:
                self.shifts[-1].phases.append((phase, t))
        self.phase = phase

    def sample(self) -> None:
        """One point of each sparkline (called at the redraw rate)."""
        cmd = self.signals.get("TCU_ClutchCmd", {})
        for k in (1, 2):
            self.spark[f"c{k}_target"].append(_num(cmd.get(f"TCU_C{k}_ForceTarget")))
            self.spark[f"c{k}_actual"].append(_num(self.signals.get(f"ACT{k}_Status", {}).get(f"ACT{k}_NormalForce")))

    def late(self, name: str, now: float) -> bool:
        cycle = self.cycle_ms[name] / 1000.0
        gaps = self.gaps.get(name)
        last = self.last_seen.get(name)
        if last is None or not gaps:
            return True
        return now - last > LATE_CYCLES * cycle or gaps[-1] > LATE_CYCLES * cycle

    def render(self, now: float, width: int = 100) -> list[str]:
        st = self.signals.get("TCU_Status", {})
        eng = self.signals.get("ENG_Status", {})
        dct = self.signals.get("DCT_Status", {})
        cmd = self.signals.get("TCU_ClutchCmd", {})
        lines = [
            "dct-monitor  (q quits)",
            f"gear actual {_gear(st.get('TCU_GearActual'))}  target {_gear(st.get('TCU_GearTarget'))}  "
            f"phase {st.get('TCU_ShiftPhase', '-')}  refused {st.get('TCU_ShiftRefused', '-')}",
            f"engine {_num(eng.get('ENG_Speed')):6.0f} rpm  input 1 {_num(dct.get('DCT_InputSpeed1')):6.0f} rpm  "
            f"input 2 {_num(dct.get('DCT_InputSpeed2')):6.0f} rpm  vehicle {_num(dct.get('DCT_VehicleSpeed')):6.1f} km/h",
            "",
            "last shifts:",
        ]
        lines += [f"  {s.line()}" for s in self.shifts] or ["  (none yet)"]
        lines.append("")
        for k in (1, 2):
            act = self.signals.get(f"ACT{k}_Status", {})
            lines.append(f"clutch {k} {str(cmd.get(f'TCU_C{k}_Mode', '-')):8s} target {_num(cmd.get(f'TCU_C{k}_ForceTarget')):6.0f} N "
                         f"{_spark(self.spark[f'c{k}_target'])}")
            lines.append(f"         {'':8s} actual {_num(act.get(f'ACT{k}_NormalForce')):6.0f} N "
                         f"{_spark(self.spark[f'c{k}_actual'])}")
        lines.append("")
        td, pd = self.signals.get("TCU_Diag", {}), self.signals.get("PLANT_Diag", {})
        lines.append(f"TCU   E2E dropped {_int(td.get('TCU_Diag_E2eDropped'))}  malformed {_int(td.get('TCU_Diag_Malformed'))}  "
                     f"unknown {_int(td.get('TCU_Diag_Unknown'))}  timeouts {_int(td.get('TCU_Diag_Timeouts'))}")
        lines.append(f"plant E2E dropped {_int(pd.get('PLANT_Diag_E2eDropped'))}  malformed {_int(pd.get('PLANT_Diag_Malformed'))}  "
                     f"unknown {_int(pd.get('PLANT_Diag_Unknown'))}  timeouts {_int(pd.get('PLANT_Diag_Timeouts'))}")
        lines.append(f"fault {st.get('TCU_FaultActive', '-')}  active DTC {st.get('TCU_ActiveDtc', '-')}")
        lines.append("")
        lines.append(f"{'message':15s} {'cycle':>6s} {'median':>7s} {'max':>7s} {'count':>7s}")
        for name, cycle in self.cycle_ms.items():
            gaps = self.gaps[name]
            med = f"{statistics.median(gaps) * 1000:7.2f}" if gaps else f"{'-':>7s}"
            mx = f"{max(gaps) * 1000:7.2f}" if gaps else f"{'-':>7s}"
            flag = "  LATE" if self.late(name, now) else ""
            lines.append(f"{name:15s} {cycle:6d} {med} {mx} {self.counts.get(name, 0):7d}{flag}")
        return [line[:width] for line in lines]


def _num(v: Any) -> float:
    return float(v) if isinstance(v, (int, float)) else 0.0


def _int(v: Any) -> str:
    return "-" if v is None else str(int(v))


def _gear(v: Any) -> str:
    s = "-" if v is None else str(v)
    return s[4:] if s.startswith("Gear") else s


def _spark(values: deque[float], top: float = 3000.0) -> str:
    n = len(SPARKS) - 1
    return "".join(SPARKS[max(0, min(n, round(v / top * n)))] for v in values)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dct-monitor", description="Live view of the TCU and the plant on a CAN bus (q or Ctrl-C quit).")
    p.add_argument("--interface", default="socketcan", help="python-can interface (default: %(default)s; udp_multicast without kernel CAN)")
    p.add_argument("--channel", default=None, help="python-can channel (default: vcan0; 239.74.163.2 for udp_multicast)")
    p.add_argument("--dbc", default=None, help=f"CAN matrix (default: $DCT_DBC, else {dbc_path(None)})")
    p.add_argument("--refresh", type=float, default=0.1, metavar="S", help="seconds between redraws (default: %(default)s)")
    return p


def _run(screen: Any, bus: can.BusABC, view: View, refresh: float) -> None:
    curses.curs_set(0)
    screen.nodelay(True)
    next_draw = 0.0
    while True:
        msg = bus.recv(timeout=0.01)
        now = time.time()
        if msg is not None and not msg.is_error_frame and not msg.is_remote_frame:
            view.feed(now, msg.arbitration_id, bytes(msg.data))
        if now >= next_draw:
            next_draw = now + refresh
            view.sample()
            height, width = screen.getmaxyx()
            screen.erase()
            for y, line in enumerate(view.render(now, width - 1)[: height - 1]):
                screen.addstr(y, 0, line)
            screen.refresh()
            key = screen.getch()
            if key in (ord("q"), ord("Q")):
                return
            if key == curses.KEY_RESIZE:
                curses.update_lines_cols()


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.refresh <= 0:
        print("dct-monitor: --refresh must be positive", file=sys.stderr)
        return 2
    db = load_db_or_exit(args.dbc, "dct-monitor")
    channel = args.channel or default_channel(args.interface)
    try:
        bus = can.Bus(interface=args.interface, channel=channel)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        print(f"dct-monitor: cannot open {args.interface} {channel}: {exc}", file=sys.stderr)
        return 1
    try:
        curses.wrapper(_run, bus, View(db), args.refresh)
    except KeyboardInterrupt:
        pass
    finally:
        bus.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
