"""Report on a candump log: shifts and their phases, jerk, actuator peaks, engine band, plots.

Why from the log alone: the same report must work on a replay's recording, on a
log of a bench run or of canplayer, without access to the processes that made
it.  Everything is decoded with the DBC (signal names, scaling, choice names,
cycle times); nothing about a frame layout is written here.

Time axis: t = 0 at the first ``DRV_Inputs`` frame (the start of a scenario),
or at the first frame of the log when it has none.  Frames are analysed in
timestamp order (a slow VM can write a migrating sender's lines out of order).

What it finds:
  * shift events from ``TCU_Status``: a shift runs from the first frame with
    ``TCU_GearTarget`` != ``TCU_GearActual`` or ``TCU_ShiftPhase`` != Idle (both
    gears engaged ones, so engaging 1st from N is no shift) until the phase is
    Idle again with target == actual; each non-Idle phase's duration is the
    time from its first frame to the next phase's first frame;
  * vehicle jerk from ``DCT_VehicleSpeed`` (see ``jerk``), its peak overall and
    per shift;
  * per actuator the peak |motor current| (``ACTn_Status``) and the peak
    electrical power (``ACT_Power``);
  * the engine speed band: min/max ``ENG_Speed`` while a gear is engaged
    (``TCU_GearActual`` not N);
  * frames with ``TCU_FaultActive`` = 1.
"""

from __future__ import annotations

import argparse
import bisect
import json
import math
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Sequence

from . import candump, dbc_path, load_db_or_exit
from .upshift_check import Series, collect

__all__ = ["Shift", "Analysis", "analyse", "jerk", "render", "plot", "main"]

#: Corner frequency of the jerk filter [Hz]; see ``jerk`` for why 3 Hz.
JERK_FC_HZ = 3.0


@dataclass
class Phase:
    name: str
    start: float  # s from t0
    duration: float | None  # None when the log ends inside it


@dataclass
class Shift:
    """One shift event from TCU_Status (times in s from t0)."""

    index: int
    from_gear: int
    to_gear: int
    start: float
    end: float | None = None  # phase back to Idle with target == actual; None if never
    gear_changed_at: float | None = None  # first frame with TCU_GearActual == to_gear
    completed: bool = False
    aborted: bool = False  # target changed to another gear before the end
    phases: list[Phase] = field(default_factory=list)
    peak_jerk: float | None = None  # m/s^3, |jerk| max between start and end + 0.3 s

    @property
    def duration(self) -> float | None:
        return None if self.end is None else self.end - self.start

    def phase_durations(self) -> dict[str, float | None]:
        """Duration per phase name (a phase entered twice adds up)."""
        out: dict[str, float | None] = {}
        for p in self.phases:
            if p.duration is None or out.get(p.name, 0.0) is None:
                out[p.name] = None
            else:
                out[p.name] = out.get(p.name, 0.0) + p.duration
        return out


@dataclass
class Peak:
    value: float | None = None
    at: float | None = None  # s from t0


@dataclass
class Analysis:
    """Everything the report found; ``series`` keeps the decoded frames for plots and expectations."""

    t0: float
    t_end: float
    t0_source: str
    series: dict[str, Series]
    gear_names: dict[int, str]
    phase_names: dict[int, str]
    shifts: list[Shift] = field(default_factory=list)
    jerk_t: list[float] = field(default_factory=list)
    jerk: list[float] = field(default_factory=list)
    peak_jerk: Peak = field(default_factory=Peak)
    jerk_fc_hz: float = JERK_FC_HZ
    current: dict[int, Peak] = field(default_factory=dict)
    power: dict[int, Peak] = field(default_factory=dict)
    engine_band: tuple[float, float] | None = None
    fault_frames: int = 0
    first_fault_at: float | None = None
    unknown_frames: int = 0
    frames: int = 0

    def rel(self, msg: str) -> list[float]:
        """Times of a message's frames in s from t0."""
        return [t - self.t0 for t in self.series[msg].times]

    def value_at(self, msg: str, signal: str, t: float) -> float | None:
        """Sample-and-hold: the signal's value in the last frame at or before t (s from t0)."""
        s = self.series[msg]
        i = bisect.bisect_right(s.times, self.t0 + t + 1e-9) - 1
        return None if i < 0 else s.values[i][signal]

    def gear_name(self, gear: int) -> str:
        return self.gear_names.get(gear, str(gear))


# --------------------------------------------------------------------------- jerk


def _butter2(x: Any, fc: float, fs: float) -> Any:
    """One pass of a 2nd-order Butterworth low-pass (bilinear, prewarped), started at rest on x[0]."""
    import numpy as np

    k = math.tan(math.pi * fc / fs)
    n = 1.0 / (1.0 + math.sqrt(2.0) * k + k * k)
    b0, b1, b2 = k * k * n, 2 * k * k * n, k * k * n
    a1, a2 = 2.0 * (k * k - 1.0) * n, (1.0 - math.sqrt(2.0) * k + k * k) * n
    y = np.empty_like(x)
    x1 = x2 = y1 = y2 = float(x[0])
    for i, xi in enumerate(x):
        yi = b0 * xi + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2
        x2, x1, y2, y1 = x1, xi, y1, yi
        y[i] = yi
    return y


def _dequantise(t: Any, v: Any, q: float) -> Any:
    """Piecewise-linear reconstruction of a staircase quantised at step q.

    Where the quantised value steps from k to k+1 the true value crossed
    (k + 1/2) q, at about the middle of the two samples: those crossings are
    the points we trust.  A plateau between crossings in opposite directions is
    a local extremum and gets its own level at its middle.  Multi-step jumps
    are spread evenly between the two samples.
    """
    import numpy as np

    k = np.round(v / q).astype(int)
    pts_t, pts_v = [float(t[0])], [float(k[0] * q)]
    prev: tuple[int, int] | None = None  # (index, direction) of the previous crossing
    for i in np.nonzero(np.diff(k))[0] + 1:
        d = 1 if k[i] > k[i - 1] else -1
        if prev is not None and prev[1] != d:
            pts_t.append(float(t[prev[0]] + t[i - 1]) / 2.0)
            pts_v.append(float(k[i - 1] * q))
        steps = abs(int(k[i] - k[i - 1]))
        for s in range(steps):
            level = k[i - 1] + d * (s + 0.5)
            pts_t.append(float(t[i - 1] + (t[i] - t[i - 1]) * (s + 1) / (steps + 1)))
            pts_v.append(float(level * q))
        prev = (int(i), d)
    pts_t.append(float(t[-1]))
    pts_v.append(float(k[-1] * q))
    return np.interp(t, pts_t, pts_v)


def jerk(times: Sequence[float], kmh: Sequence[float], q_kmh: float, period: float,
         fc: float = JERK_FC_HZ) -> tuple[list[float], list[float]]:
    """Longitudinal jerk [m/s^3] from vehicle speed samples quantised at ``q_kmh``.

    Filter choice: DCT_VehicleSpeed steps in 0.25 km/h (0.069 m/s).  Twice
    differentiated at 100 Hz one step is a jerk of ~700 m/s^3, and a slowly
    accelerating car produces such steps at a few Hz, inside any comfort band:
    a plain low-pass at 10 Hz (the sim's comfort filter) leaves 17-41 m/s^3 of
    pure quantisation jerk, still 7 m/s^3 at 4 Hz.  So we first undo the
    staircase (``_dequantise``: a line through the step crossings), resample it
    on a uniform grid of the message's cycle time, then low-pass it with a
    2nd-order Butterworth at 3 Hz run forward and backward (zero phase, so jerk
    peaks stay aligned with the shift phases; 4th-order roll-off).  Measured on
    synthetic quantised ramps: false jerk below 0.7 m/s^3 for any constant
    acceleration 0.1..3 m/s^2, while a 10 m/s^3 jerk lasting 0.2 s (a torque
    phase) reads 9.4-10.2 m/s^3.  The price: content above ~3 Hz (driveline
    shuffle) is not seen, so peaks are lower than the sim's 10 Hz figure from
    unquantised speeds.  Returns (grid times, jerk), both empty below 8 samples.
    """
    import numpy as np

    if len(times) < 8:
        return [], []
    t = np.asarray(times, dtype=float)
    v = np.asarray(kmh, dtype=float) / 3.6
    v = _dequantise(t, v, q_kmh / 3.6)
    grid = np.arange(t[0], t[-1], period)
    if len(grid) < 8:
        return [], []
    vg = np.interp(grid, t, v)
    fs = 1.0 / period
    vf = _butter2(_butter2(vg, fc, fs)[::-1], fc, fs)[::-1]
    j = (vf[2:] - 2.0 * vf[1:-1] + vf[:-2]) * fs * fs
    return list(map(float, grid[1:-1])), list(map(float, j))


# --------------------------------------------------------------------------- analysis


def _choices(db: Any, msg: str, sig: str) -> dict[int, str]:
    s = db.get_message_by_name(msg).get_signal_by_name(sig)
    return {int(k): str(v) for k, v in (s.choices or {}).items()}


def _choice_value(names: dict[int, str], name: str) -> int:
    for k, v in names.items():
        if v == name:
            return k
    raise KeyError(name)


def _find_shifts(rows: list[tuple[float, int, int, int]], idle: int, phase_names: dict[int, str]) -> list[Shift]:
    """Shift events from (t, actual, target, phase) rows (t from t0)."""
    shifts: list[Shift] = []
    cur: Shift | None = None
    for t, actual, target, phase in rows:
        if cur is not None and target != cur.to_gear and not (phase == idle and target == actual):
            cur.aborted = True  # retargeted: close it, a new one starts below
            cur.end = t
            _close_phase(cur, t)
            cur = None
        if cur is None:
            if (target != actual or phase != idle) and actual != 0 and target != 0:
                cur = Shift(len(shifts) + 1, actual, target, t)
                shifts.append(cur)
            else:
                continue
        if actual == cur.to_gear and cur.gear_changed_at is None:
            cur.gear_changed_at = t
        if phase == idle and target == actual:
            cur.end = t
            cur.completed = actual == cur.to_gear
            _close_phase(cur, t)
            cur = None
            continue
        if phase != idle:
            name = phase_names.get(phase, str(phase))
            if not cur.phases or cur.phases[-1].name != name or cur.phases[-1].duration is not None:
                _close_phase(cur, t)
                cur.phases.append(Phase(name, t, None))
    return shifts


def _close_phase(s: Shift, t: float) -> None:
    if s.phases and s.phases[-1].duration is None:
        s.phases[-1].duration = t - s.phases[-1].start


def _peak(times: list[float], values: list[float], absolute: bool) -> Peak:
    if not values:
        return Peak()
    key = (lambda i: abs(values[i])) if absolute else (lambda i: values[i])
    i = max(range(len(values)), key=key)
    return Peak(values[i], times[i])


def analyse(db: Any, frames: Sequence[candump.Frame], jerk_fc: float = JERK_FC_HZ, channel: str | None = None,
            t0: float | None = None) -> Analysis:
    """Analyse a log's frames (any order); see the module docstring for what is found.

    ``t0`` (a log timestamp) overrides the time origin, e.g. the replay's scenario start.
    """
    frames = sorted((f for f in frames if channel is None or f.channel == channel), key=lambda f: f.timestamp)
    series, unknown = collect(db, frames)
    drv = series["DRV_Inputs"].times
    if t0 is not None:
        src = "given start"
    elif drv:
        t0, src = drv[0], "first DRV_Inputs frame"
    elif frames:
        t0, src = frames[0].timestamp, "first frame"
    else:
        t0, src = 0.0, "empty log"
    gear_names = _choices(db, "TCU_Status", "TCU_GearActual")
    phase_names = _choices(db, "TCU_Status", "TCU_ShiftPhase")
    a = Analysis(t0=t0, t_end=(frames[-1].timestamp - t0) if frames else 0.0, t0_source=src, series=series,
                 gear_names=gear_names, phase_names=phase_names, jerk_fc_hz=jerk_fc, unknown_frames=unknown,
                 frames=len(frames))
    st = series["TCU_Status"]
    rows = [(t - t0, int(v["TCU_GearActual"]), int(v["TCU_GearTarget"]), int(v["TCU_ShiftPhase"]))
            for t, v in zip(st.times, st.values)]
    a.shifts = _find_shifts(rows, _choice_value(phase_names, "Idle"), phase_names)
    faults = [t - t0 for t, v in zip(st.times, st.values) if v["TCU_FaultActive"] >= 0.5]
    a.fault_frames, a.first_fault_at = len(faults), (faults[0] if faults else None)

    dct = db.get_message_by_name("DCT_Status")
    vs = series["DCT_Status"]
    q = dct.get_signal_by_name("DCT_VehicleSpeed").scale
    a.jerk_t, a.jerk = jerk([t - t0 for t in vs.times], vs.column("DCT_VehicleSpeed"), q, (dct.cycle_time or 10) / 1000.0, jerk_fc)
    a.peak_jerk = _peak(a.jerk_t, a.jerk, absolute=True)
    for s in a.shifts:
        hi = (s.end if s.end is not None else a.t_end) + 0.3  # the car settles after the End phase
        win = [abs(j) for t, j in zip(a.jerk_t, a.jerk) if s.start <= t <= hi]
        s.peak_jerk = max(win) if win else None

    for n in (1, 2):
        act = series[f"ACT{n}_Status"]
        a.current[n] = _peak(a.rel(f"ACT{n}_Status"), act.column(f"ACT{n}_MotorCurrent"), absolute=True)
        pw = series["ACT_Power"]
        a.power[n] = _peak(a.rel("ACT_Power"), pw.column(f"ACT{n}_ElecPower"), absolute=False)

    eng = series["ENG_Status"]
    in_gear = [v["ENG_Speed"] for t, v in zip(eng.times, eng.values)
               if (g := a.value_at("TCU_Status", "TCU_GearActual", t - t0)) is not None and int(g) != 0]
    a.engine_band = (min(in_gear), max(in_gear)) if in_gear else None
    return a


# --------------------------------------------------------------------------- output


def _f(v: float | None, fmt: str = ".3f") -> str:
    return "-" if v is None else format(v, fmt)


def render(a: Analysis) -> str:
    """The report as text."""
    lines = [f"t = 0 at the {a.t0_source} ({a.t0:.6f}); log ends at t = {a.t_end:.3f} s, {a.frames} frames"
             + (f", {a.unknown_frames} with ids not in the DBC" if a.unknown_frames else "")]
    lines.append(f"shifts: {len(a.shifts)}")
    for s in a.shifts:
        state = "aborted" if s.aborted else ("completed" if s.completed else "not finished")
        lines.append(f"  #{s.index} {a.gear_name(s.from_gear)} -> {a.gear_name(s.to_gear)} at {s.start:.3f} s, "
                     f"{_f(s.duration and s.duration * 1e3, '.0f')} ms, {state}; gear changed at {_f(s.gear_changed_at)} s; "
                     f"peak jerk {_f(s.peak_jerk, '.2f')} m/s^3")
        lines.append("     " + ", ".join(f"{p.name} {_f(p.duration and p.duration * 1e3, '.0f')} ms" for p in s.phases))
    lines.append(f"peak jerk: {_f(a.peak_jerk.value, '.2f')} m/s^3 at {_f(a.peak_jerk.at)} s "
                 f"(DCT_VehicleSpeed dequantised, {a.jerk_fc_hz:g} Hz zero-phase Butterworth)")
    for n in (1, 2):
        c, p = a.current[n], a.power[n]
        lines.append(f"actuator {n}: peak |current| {_f(c.value, '.2f')} A at {_f(c.at)} s, "
                     f"peak electrical power {_f(p.value, '.2f')} W at {_f(p.at)} s")
    band = a.engine_band
    lines.append(f"engine speed in gear: {_f(band and band[0], '.0f')} .. {_f(band and band[1], '.0f')} rpm")
    lines.append(f"TCU faults: {a.fault_frames} TCU_Status frames with TCU_FaultActive=1"
                 + (f", first at {a.first_fault_at:.3f} s" if a.first_fault_at is not None else ""))
    return "\n".join(lines)


def to_json(a: Analysis) -> dict[str, Any]:
    """The report as plain data (times in s from t0)."""
    return {
        "t0": a.t0, "t0_source": a.t0_source, "t_end": a.t_end, "frames": a.frames, "unknown_frames": a.unknown_frames,
        "shifts": [{**asdict(s), "from": a.gear_name(s.from_gear), "to": a.gear_name(s.to_gear), "duration": s.duration,
                    "phase_durations": s.phase_durations()} for s in a.shifts],
        "peak_jerk": asdict(a.peak_jerk), "jerk_fc_hz": a.jerk_fc_hz,
        "actuators": {str(n): {"peak_current_a": asdict(a.current[n]), "peak_power_w": asdict(a.power[n])} for n in (1, 2)},
        "engine_band_rpm": list(a.engine_band) if a.engine_band else None,
        "fault_frames": a.fault_frames, "first_fault_at": a.first_fault_at,
    }


#: Panels of the plot, Figure 21 of the paper: (title, unit, [(message, signal, label)]).
PANELS = [
    ("motor angle", "rad", [("ACT1_Status", "ACT1_MotorAngle", "actuator 1"), ("ACT2_Status", "ACT2_MotorAngle", "actuator 2")]),
    ("motor current", "A", [("ACT1_Status", "ACT1_MotorCurrent", "actuator 1"), ("ACT2_Status", "ACT2_MotorCurrent", "actuator 2")]),
    ("motor speed", "rad/s", [("ACT1_Status", "ACT1_MotorSpeed", "actuator 1"), ("ACT2_Status", "ACT2_MotorSpeed", "actuator 2")]),
    ("normal force", "N", [("ACT1_Status", "ACT1_NormalForce", "clutch 1"), ("ACT2_Status", "ACT2_NormalForce", "clutch 2")]),
    ("speeds", "rpm", [("ENG_Status", "ENG_Speed", "engine"), ("DCT_Status", "DCT_InputSpeed1", "input shaft 1"),
                       ("DCT_Status", "DCT_InputSpeed2", "input shaft 2")]),
    ("output torque", "Nm", [("DCT_Status", "DCT_OutputTorque", "output")]),
]


def plot(a: Analysis, out: str | Path, window: tuple[float, float] | None = None, title: str | None = None) -> None:
    """Write the stacked-panel PNG (Agg backend: no display needed); shift phases are shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lo, hi = window if window else (0.0, max(a.t_end, 1e-3))
    fig, axes = plt.subplots(len(PANELS), 1, sharex=True, figsize=(8.0, 2.0 * len(PANELS)), constrained_layout=True)
    shades = {"Fill": "#dde8f5", "Torque": "#f7e3c8", "Inertia": "#e1f0d8", "End": "#eeeeee"}
    for ax, (name, unit, curves) in zip(axes, PANELS):
        for msg, sig, label in curves:
            t = a.rel(msg)
            ys = a.series[msg].column(sig)
            pts = [(x, y) for x, y in zip(t, ys) if lo <= x <= hi]
            if pts:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], label=label, linewidth=1.0)
        for s in a.shifts:
            for p in s.phases:
                end = p.start + p.duration if p.duration is not None else a.t_end
                if end >= lo and p.start <= hi:
                    ax.axvspan(max(p.start, lo), min(end, hi), color=shades.get(p.name, "#f0f0f0"), zorder=0)
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(True, linewidth=0.3)
        if len(curves) > 1:
            ax.legend(loc="upper right", fontsize=7)
    axes[-1].set_xlabel("time [s]")
    axes[-1].set_xlim(lo, hi)
    if title:
        axes[0].set_title(title)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def _window(text: str) -> tuple[float, float]:
    lo, sep, hi = text.partition(":")
    try:
        if not sep:
            raise ValueError
        out = (float(lo), float(hi))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected T0:T1 in seconds, got {text!r}") from None
    if out[1] <= out[0]:
        raise argparse.ArgumentTypeError(f"empty window {text!r}")
    return out


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="dct-report",
        description="Report on a candump log: shifts with phase durations, peak jerk, actuator current and power, "
                    "engine speed band; optionally a Figure-21-style PNG.",
        epilog="Exit status: 0 report written, 2 the log, the DBC or an output could not be read or written.",
    )
    p.add_argument("log", help="candump -l/-L log file")
    p.add_argument("--dbc", default=None, help=f"CAN matrix (default: $DCT_DBC, else {dbc_path(None)})")
    p.add_argument("--png", metavar="OUT.png", default=None, help="write the stacked-panel plot here")
    p.add_argument("--json", action="store_true", help="print the report as JSON instead of text")
    p.add_argument("--channel", default=None, help="only use frames of this CAN channel (default: all)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--window", type=_window, default=None, metavar="T0:T1", help="plot only this time window (s from t0)")
    g.add_argument("--shift", type=int, default=None, metavar="N", help="plot shift N (1-based) with 0.3 s before and 0.5 s after")
    p.add_argument("--jerk-fc", type=float, default=JERK_FC_HZ, metavar="HZ",
                   help="corner frequency of the jerk filter (default: %(default)s)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    db = load_db_or_exit(args.dbc, "dct-report")
    try:
        frames, stats = candump.read_log(args.log, warn=None)
    except OSError as exc:
        print(f"dct-report: cannot read {args.log}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    for bad in stats.bad[:5]:
        print(f"dct-report: warning: {bad}", file=sys.stderr)
    if len(stats.bad) > 5:
        print(f"dct-report: warning: {len(stats.bad) - 5} more bad lines", file=sys.stderr)
    a = analyse(db, frames, args.jerk_fc, args.channel)
    print(json.dumps(to_json(a), indent=2) if args.json else render(a))
    if args.png:
        window, title = args.window, Path(args.log).name
        if args.shift is not None:
            if not 1 <= args.shift <= len(a.shifts):
                print(f"dct-report: --shift {args.shift}: the log has {len(a.shifts)} shifts", file=sys.stderr)
                return 2
            s = a.shifts[args.shift - 1]
            window = (s.start - 0.3, (s.end if s.end is not None else a.t_end) + 0.5)
            title = f"{title}: shift {a.gear_name(s.from_gear)} -> {a.gear_name(s.to_gear)}"
        try:
            plot(a, args.png, window, title)
        except OSError as exc:
            print(f"dct-report: cannot write {args.png}: {exc.strerror or exc}", file=sys.stderr)
            return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
