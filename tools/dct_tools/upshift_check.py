"""Check a candump recording of a launch and 1 -> 2 upshift against the DBC.

Why: the emulator's processes (tcu, plant, driver) only prove themselves on
the bus.  This reads what actually went over it and checks the properties
the README promises, with thresholds as options and every measurement
printed (and optionally written as JSON for the closing notes):

  a. periods   every DBC message is present at its GenMsgCycleTime
  b. upshift   TCU_GearActual 1 then 2, via Fill > Torque > Inertia > End > Idle
  c. forces    per clutch, ACTn_NormalForce agrees with TCU_ClutchCmd in sign and timing
  d. frames    DLCs match the DBC, E2E checksums and alive counters are right

All signal names, choice values and cycle times come from the DBC.  The shift, its
phases and the message periods are measured by ``dct_tools.analysis``, the one
analyser every tool uses; this module judges them.
"""

from __future__ import annotations

import argparse
import bisect
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from . import analysis, candump, dbc_path, e2e, load_db_or_exit
from .analysis import Series, collect  # noqa: F401  (re-exported: the decoded-log types live in analysis)

PHASES = ("Fill", "Torque", "Inertia", "End")


@dataclass
class Options:
    """Thresholds of the checks (defaults are the documented acceptance criteria)."""

    skip_start: float = 0.5  # s ignored at the start of each message's stream
    period_tol: float = 0.05  # relative tolerance of the median period
    max_gap_periods: float = 3.0
    force_on: float = 200.0  # N: Force-mode targets above this must produce force
    force_hold: float = 0.150  # s the Force command must have held
    force_min: float = 50.0  # N the reported force must exceed then
    open_hold: float = 0.300  # s the Open command must have held
    open_max: float = 50.0  # N the reported force must stay below then
    max_lag: float = 0.150  # s
    lag_search: float = 0.500  # s
    e2e: bool = True
    channel: str | None = None


@dataclass
class Result:
    """One check: its verdict, why it failed, and what was measured."""

    name: str
    passed: bool = True
    failures: list[str] = field(default_factory=list)
    data: dict[str, Any] = field(default_factory=dict)

    def fail(self, reason: str) -> None:
        self.passed = False
        self.failures.append(reason)

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "pass": self.passed, "failures": self.failures, **self.data}


# --------------------------------------------------------------------------- input


def _choice(db: Any, msg: str, signal: str, name: str) -> int:
    return analysis.choice_value(db, msg, signal, name)


def _ms(seconds: float | None) -> float | None:
    return None if seconds is None else round(seconds * 1e3, 3)


# --------------------------------------------------------------------------- a. periods


def check_periods(db: Any, series: dict[str, Series], t_ref: float, opt: Options) -> list[Result]:
    """Presence and period of every cyclic DBC message, measured from its own first frame."""
    results = []
    for msg in db.messages:
        if not msg.cycle_time:
            continue  # event-sent (the lockstep control frames)
        r = Result(f"period {msg.name}")
        s = series[msg.name]
        cycle = msg.cycle_time
        r.data.update(message=msg.name, count=len(s.frames), cycle_ms=cycle, median_ms=None, p99_ms=None, max_gap_ms=None)
        results.append(r)
        ps = analysis.period_stats((f.timestamp for f in s.frames), opt.skip_start)
        if not ps.count:
            r.fail(f"{msg.name} missing: no frames in the log")
            continue
        if ps.median is None:
            r.fail(f"{msg.name}: only {ps.kept} frames after the first {opt.skip_start} s, cannot measure its period")
            continue
        med, gap = ps.median, ps.max_gap
        at = ps.max_gap_at - t_ref
        r.data.update(median_ms=_ms(med), p99_ms=_ms(ps.p99), max_gap_ms=_ms(gap), max_gap_at_s=round(at, 6),
                      first_s=round(ps.first - t_ref, 6), last_s=round(ps.last - t_ref, 6))
        cyc = cycle / 1000.0
        off = med / cyc - 1.0
        if abs(off) > opt.period_tol:
            r.fail(f"{msg.name}: median period {med * 1e3:.2f} ms is {off * 100:+.1f} % off the {cycle} ms cycle (limit {opt.period_tol * 100:g} %)")
        if gap > opt.max_gap_periods * cyc:
            r.fail(f"{msg.name}: gap of {gap * 1e3:.1f} ms at t={at:.3f} s exceeds {opt.max_gap_periods:g} periods ({opt.max_gap_periods * cycle:g} ms)")
    return results


# --------------------------------------------------------------------------- b. upshift


def check_upshift(db: Any, series: dict[str, Series], t_ref: float) -> Result:
    """Gear 1 then 2, and the 1 -> 2 shift runs Fill, Torque, Inertia, End, then Idle."""
    r = Result("upshift 1->2")
    msg = "TCU_Status"
    g1 = _choice(db, msg, "TCU_GearActual", "Gear1")
    g2 = _choice(db, msg, "TCU_GearActual", "Gear2")
    rows = analysis.shift_rows(series, t_ref)
    r.data.update(gear1_at_s=None, gear2_at_s=None, shift_start_s=None, phases=[], phase_ms={}, gear2_in_phase=None,
                  slip_reversal_s=None, sync_s=None, inertia_from_slip_ms=None)
    if not rows:
        r.fail("no decodable TCU_Status frames")
        return r
    i1 = next((i for i, row in enumerate(rows) if row[1] == g1), None)
    if i1 is None:
        r.fail("TCU_GearActual never becomes 1 (Gear1)")
        return r
    r.data["gear1_at_s"] = round(rows[i1][0], 6)
    if any(row[1] == g2 for row in rows[:i1]):
        r.fail("TCU_GearActual is 2 before it is ever 1")
    i2 = next((i for i in range(i1, len(rows)) if rows[i][1] == g2), None)
    if i2 is None:
        r.fail("TCU_GearActual never becomes 2 (Gear2) after Gear1")
    else:
        r.data["gear2_at_s"] = round(rows[i2][0], 6)
    # The shift as the one analyser finds it (dct_tools.analysis): the first Gear1 -> Gear2
    # one after Gear1 was reached.
    sh = next((s for s in analysis.shifts(db, series, t_ref)
               if s.from_gear == g1 and s.to_gear == g2 and s.start >= rows[i1][0]), None)
    if sh is None:
        r.fail("no 1->2 shift: never TCU_GearTarget=Gear2 while TCU_GearActual=Gear1")
        return r
    r.data["shift_start_s"] = round(sh.start, 6)
    gears = analysis.choices(db, msg, "TCU_GearActual")
    if sh.aborted:
        during = sh.phases[-1].name if sh.phases else "Idle"
        r.fail(f"shift aborted: TCU_GearTarget={gears.get(sh.retarget, sh.retarget)} at t={sh.end:.3f} s during {during}")
    elif sh.idle_at is not None and sh.gear_at_idle != g2:
        r.fail(f"shift back to Idle at t={sh.idle_at:.3f} s with TCU_GearActual={gears.get(sh.gear_at_idle, sh.gear_at_idle)}, "
               "not Gear2")
    if sh.gear_changed_at is not None:
        r.data["gear2_in_phase"] = sh.phase_at(sh.gear_changed_at)
    seq = [p.name for p in sh.phases]
    r.data["phases"] = seq
    r.data["phase_ms"] = {name: _ms(d) for name, d in sh.phase_durations().items()}
    torque = next((p.start for p in sh.phases if p.name == "Torque"), None)
    r.data.update(inertia_from_slip(series, t_ref, torque) if torque is not None else {})
    if seq != list(PHASES):
        r.fail(f"shift phases ran {' > '.join(seq) or '(none)'}, expected {' > '.join(PHASES)}")
    if seq and sh.idle_at is None and not sh.aborted:
        r.fail("shift phase never returns to Idle")
    return r


def inertia_from_slip(series: dict[str, Series], t_ref: float, torque_start: float) -> dict[str, float | None]:
    """The 1 -> 2 upshift's inertia phase from the plant's speeds on the bus, not from the TCU's
    phases: the on-coming clutch's slip (ENG_Speed - DCT_InputSpeed2, each DCT_Status frame with the
    last ENG_Status before it) reverses (its largest value after the TCU's Torque phase starts, up to
    the synchronisation) and reaches zero (the synchronisation). The same definition as the closed
    loop's `Trace::physical_phases` (sim/src/paper.rs), on the bus's quantised values."""
    eng, dct = series["ENG_Status"], series["DCT_Status"]
    none = {"slip_reversal_s": None, "sync_s": None, "inertia_from_slip_ms": None}
    slip, j = [], -1
    for t, v in zip(dct.times, dct.values):
        while j + 1 < len(eng.times) and eng.times[j + 1] <= t:
            j += 1
        if j >= 0 and t - t_ref >= torque_start:
            slip.append((t - t_ref, eng.values[j]["ENG_Speed"] - v["DCT_InputSpeed2"]))
    end = next((i for i, (_, s) in enumerate(slip) if s <= 0.0), None)
    if end is None or end == 0:
        return none
    reversal = max(slip[:end], key=lambda x: x[1])[0]
    return {"slip_reversal_s": round(reversal, 6), "sync_s": round(slip[end][0], 6),
            "inertia_from_slip_ms": _ms(slip[end][0] - reversal)}


# --------------------------------------------------------------------------- c. forces


def _since(flags: Sequence[bool], times: Sequence[float]) -> list[float | None]:
    """For each sample, the time the current run of True flags started (None when False)."""
    out: list[float | None] = []
    start = None
    for f, t in zip(flags, times):
        start = (start if start is not None else t) if f else None
        out.append(start)
    return out


def check_clutch(db: Any, series: dict[str, Series], n: int, t_ref: float, opt: Options) -> Result:
    """ACTn_NormalForce against TCU_Cn_Mode/TCU_Cn_ForceTarget: sign (hold rules) and lag."""
    r = Result(f"clutch {n} force")
    cmd, act = series["TCU_ClutchCmd"], series[f"ACT{n}_Status"]
    force_mode = _choice(db, "TCU_ClutchCmd", f"TCU_C{n}_Mode", "Force")
    open_mode = _choice(db, "TCU_ClutchCmd", f"TCU_C{n}_Mode", "Open")
    tc = cmd.times
    modes = [int(v) for v in cmd.column(f"TCU_C{n}_Mode")]
    targets = cmd.column(f"TCU_C{n}_ForceTarget")
    ta, fa = act.times, act.column(f"ACT{n}_NormalForce")
    r.data.update(clutch=n, force_checked=0, force_violations=0, open_checked=0, open_violations=0,
                  first_violation=None, force_samples=0, lag_ms=None, mae_n=None, mae_at_zero_n=None, cmd_span_n=None)
    if not tc or not ta:
        r.fail(f"clutch {n}: no {'TCU_ClutchCmd' if not tc else f'ACT{n}_Status'} frames to compare")
        return r
    on_since = _since([m == force_mode and x > opt.force_on for m, x in zip(modes, targets)], tc)
    open_since = _since([m == open_mode for m in modes], tc)
    # Effective commanded force: the target in Force mode, nothing otherwise (Open releases;
    # Position only brings the plates to the kiss point).
    eff = [x if m == force_mode else 0.0 for m, x in zip(modes, targets)]
    d = r.data
    force_idx: list[int] = []
    for j, (t, f) in enumerate(zip(ta, fa)):
        i = bisect.bisect_right(tc, t) - 1
        if i < 0:
            continue
        if modes[i] == force_mode:
            force_idx.append(j)
        on, op = on_since[i], open_since[i]
        if on is not None and t - on >= opt.force_hold:
            d["force_checked"] += 1
            if not f > opt.force_min:
                d["force_violations"] += 1
                d["first_violation"] = d["first_violation"] or (
                    f"t={t - t_ref:.3f} s: Force {targets[i]:.0f} N held {(t - on) * 1e3:.0f} ms but ACT{n}_NormalForce={f:.1f} N (<= {opt.force_min:g})")
        if op is not None and t - op >= opt.open_hold:
            d["open_checked"] += 1
            if not f < opt.open_max:
                d["open_violations"] += 1
                d["first_violation"] = d["first_violation"] or (
                    f"t={t - t_ref:.3f} s: Open held {(t - op) * 1e3:.0f} ms but ACT{n}_NormalForce={f:.1f} N (>= {opt.open_max:g})")
    if d["force_violations"]:
        r.fail(f"clutch {n} sign: {d['force_violations']}/{d['force_checked']} samples with Force > {opt.force_on:g} N held "
               f"{opt.force_hold * 1e3:g} ms report <= {opt.force_min:g} N; first {d['first_violation']}")
    if d["open_violations"]:
        r.fail(f"clutch {n} sign: {d['open_violations']}/{d['open_checked']} samples with Open held {opt.open_hold * 1e3:g} ms "
               f"report >= {opt.open_max:g} N")
    if not d["force_checked"]:
        r.fail(f"clutch {n} sign: no sample where Force > {opt.force_on:g} N had held {opt.force_hold * 1e3:g} ms")
    if not d["open_checked"]:
        r.fail(f"clutch {n} sign: no sample where Open had held {opt.open_hold * 1e3:g} ms")
    # Timing: the lag (in ACT cycle steps) minimising mean |reported - command delayed by lag|.
    d["force_samples"] = len(force_idx)
    if not force_idx:
        r.fail(f"clutch {n} timing: no Force-mode samples to estimate the lag from")
        return r
    d["cmd_span_n"] = round(max(targets[i] for i in range(len(tc)) if modes[i] == force_mode)
                            - min(targets[i] for i in range(len(tc)) if modes[i] == force_mode), 3)
    step = (db.get_message_by_name(f"ACT{n}_Status").cycle_time or 10) / 1000.0
    best: tuple[float, float] | None = None
    mae_by_lag = {}
    for k in range(int(round(opt.lag_search / step)) + 1):
        lag = k * step
        errs = []
        for j in force_idx:
            i = bisect.bisect_right(tc, ta[j] - lag) - 1
            if i >= 0:
                errs.append(abs(fa[j] - eff[i]))
        if not errs:
            continue
        mae = sum(errs) / len(errs)
        mae_by_lag[round(lag * 1e3)] = round(mae, 3)
        if best is None or mae < best[1] - 1e-9:  # ties keep the smaller lag
            best = (lag, mae)
    assert best is not None
    d["lag_ms"], d["mae_n"] = _ms(best[0]), round(best[1], 3)
    d["mae_at_zero_n"] = mae_by_lag.get(0)
    d["mae_by_lag_ms"] = mae_by_lag
    if best[0] > opt.max_lag + 1e-9:
        r.fail(f"clutch {n} timing: ACT{n}_NormalForce lags the command by {best[0] * 1e3:.0f} ms "
               f"(limit {opt.max_lag * 1e3:g} ms, mean abs error {best[1]:.1f} N at that lag)")
    return r


# --------------------------------------------------------------------------- d. frames / E2E


def check_frames(db: Any, series: dict[str, Series], opt: Options) -> list[Result]:
    """DLC per message; for E2E-protected messages also checksum and alive counter continuity."""
    results = []
    for msg in db.messages:
        s = series[msg.name]
        protected = opt.e2e and e2e.is_protected(msg)
        r = Result(f"frames {msg.name}")
        r.data.update(message=msg.name, decode_errors=s.decode_errors, e2e=protected, crc_errors=0, counter_jumps=0)
        if s.decode_errors:
            r.fail(f"{msg.name}: {s.decode_errors} frames with a DLC other than {msg.length} or undecodable")
        if protected:
            prev = None
            for f in s.frames:
                if len(f.data) != msg.length:
                    continue
                if not e2e.check(db, msg.name, f.data):
                    r.data["crc_errors"] += 1
                ctr = e2e.alive_counter(db, msg.name, f.data)
                if prev is not None and ctr != e2e.next_counter(prev):
                    r.data["counter_jumps"] += 1
                prev = ctr
            if r.data["crc_errors"]:
                r.fail(f"{msg.name}: {r.data['crc_errors']} frames with a wrong E2E checksum or counter > {e2e.COUNTER_MAX}")
            if r.data["counter_jumps"]:
                r.fail(f"{msg.name}: alive counter did not advance by one {r.data['counter_jumps']} times")
        results.append(r)
    return results


# --------------------------------------------------------------------------- driver


def analyse(db: Any, frames: Sequence[candump.Frame], opt: Options | None = None) -> dict[str, Any]:
    """Run every check; returns {'pass', 'periods', 'upshift', 'clutches', 'frames', ...} (Result objects)."""
    opt = opt or Options()
    # Analyse in the order the frames were sent: their kernel timestamps. The order of
    # the lines can differ when a sender migrates between CPUs (vcan hands each frame to
    # the current CPU's backlog), which a slow VM makes visible.
    frames = sorted(frames, key=lambda f: f.timestamp)
    series, unknown = collect(db, frames, opt.channel)
    stamps = [f.timestamp for f in frames if opt.channel is None or f.channel == opt.channel]
    t_ref = min(stamps) if stamps else 0.0
    out: dict[str, Any] = {
        "t0": t_ref,
        "unknown_frames": unknown,
        "periods": check_periods(db, series, t_ref, opt),
        "upshift": check_upshift(db, series, t_ref),
        "clutches": [check_clutch(db, series, n, t_ref, opt) for n in (1, 2)],
        "frames": check_frames(db, series, opt),
    }
    out["pass"] = all(r.passed for r in _all_results(out))
    return out


def _all_results(out: dict[str, Any]) -> list[Result]:
    return [*out["periods"], out["upshift"], *out["clutches"], *out["frames"]]


def failures(out: dict[str, Any]) -> list[str]:
    """Every failure reason of an analysis, flattened (handy for tests and the summary)."""
    return [reason for r in _all_results(out) for reason in r.failures]


def _fmt(v: Any) -> str:
    return "-" if v is None else (f"{v:.2f}" if isinstance(v, float) else str(v))


def render(out: dict[str, Any], opt: Options) -> str:
    lines = [f"a. periods (skip first {opt.skip_start:g} s, median within {opt.period_tol * 100:g} %, gap <= {opt.max_gap_periods:g} periods)"]
    lines.append(f"  {'message':<15}{'count':>7}{'cycle':>7}{'median':>9}{'p99':>9}{'max gap':>9}  result")
    for r in out["periods"]:
        d = r.data
        lines.append(f"  {d['message']:<15}{d['count']:>7}{_fmt(d['cycle_ms']):>7}{_fmt(d['median_ms']):>9}{_fmt(d['p99_ms']):>9}"
                     f"{_fmt(d['max_gap_ms']):>9}  {'pass' if r.passed else 'FAIL'}")
    u = out["upshift"]
    lines.append(f"b. upshift 1->2: {'pass' if u.passed else 'FAIL'}  gear1 at {_fmt(u.data['gear1_at_s'])} s, gear2 at "
                 f"{_fmt(u.data['gear2_at_s'])} s, shift from {_fmt(u.data['shift_start_s'])} s, actual=2 during {_fmt(u.data['gear2_in_phase'])}")
    for p, ms in u.data["phase_ms"].items():
        lines.append(f"  {p:<8} {_fmt(ms):>9} ms")
    lines.append(f"  inertia from the slip: {_fmt(u.data.get('inertia_from_slip_ms'))} ms (reversal at "
                 f"{_fmt(u.data.get('slip_reversal_s'))} s, synchronised at {_fmt(u.data.get('sync_s'))} s)")
    lines.append(f"c. clutch forces (Force>{opt.force_on:g} N held {opt.force_hold * 1e3:g} ms -> >{opt.force_min:g} N; "
                 f"Open held {opt.open_hold * 1e3:g} ms -> <{opt.open_max:g} N; lag <= {opt.max_lag * 1e3:g} ms)")
    for r in out["clutches"]:
        d = r.data
        lines.append(f"  clutch {d['clutch']}: force {d['force_checked'] - d['force_violations']}/{d['force_checked']} ok, "
                     f"open {d['open_checked'] - d['open_violations']}/{d['open_checked']} ok, lag {_fmt(d['lag_ms'])} ms, "
                     f"MAE {_fmt(d['mae_n'])} N (at 0 ms {_fmt(d['mae_at_zero_n'])} N), {d['force_samples']} Force samples, "
                     f"span {_fmt(d['cmd_span_n'])} N  {'pass' if r.passed else 'FAIL'}")
    bad = [r for r in out["frames"] if not r.passed]
    lines.append(f"d. frames/E2E: {'pass' if not bad else 'FAIL'} ("
                 + ", ".join(f"{r.data['message']} crc_err={r.data['crc_errors']} jumps={r.data['counter_jumps']}"
                             for r in out["frames"] if r.data["e2e"]) + ")")
    fl = failures(out)
    if fl:
        lines.append("failures:")
        lines.extend(f"  - {f}" for f in fl)
    lines.append("RESULT: " + ("PASS" if out["pass"] else f"FAIL ({len(fl)} failures)"))
    return "\n".join(lines)


def to_json(out: dict[str, Any], log: str, stats: candump.ParseStats, opt: Options) -> dict[str, Any]:
    return {
        "log": log,
        "pass": out["pass"],
        "options": {k: v for k, v in vars(opt).items()},
        "parse": {"frames": stats.frames, "remote": stats.remote, "error": stats.error, "bad_lines": stats.bad},
        "unknown_frames": out["unknown_frames"],
        "periods": [r.as_dict() for r in out["periods"]],
        "upshift": out["upshift"].as_dict(),
        "clutches": [r.as_dict() for r in out["clutches"]],
        "frames": [r.as_dict() for r in out["frames"]],
        "failures": failures(out),
    }


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="dct-check-upshift",
        description="Check a candump log of a launch + 1->2 upshift: message periods, shift phases, clutch forces, E2E.",
        epilog="Exit status: 0 all checks pass, 1 a check failed, 2 the log or DBC could not be read.",
    )
    p.add_argument("log", help="candump -l/-L log file")
    p.add_argument("--dbc", default=None, help=f"CAN matrix (default: $DCT_DBC, else {dbc_path(None)})")
    p.add_argument("--json", metavar="OUT", default=None, help="also write every measurement as JSON to OUT")
    p.add_argument("--channel", default=None, help="only use frames of this CAN channel (default: all)")
    p.add_argument("--skip-start", type=float, default=0.5, metavar="S",
                   help="seconds ignored at the start of each message's stream for the period check (default: %(default)s)")
    p.add_argument("--period-tol", type=float, default=5.0, metavar="PCT",
                   help="allowed deviation of the median period from GenMsgCycleTime, %% (default: %(default)s)")
    p.add_argument("--max-gap-periods", type=float, default=3.0, metavar="N",
                   help="largest allowed gap between two frames, in cycle times (default: %(default)s)")
    p.add_argument("--force-on", type=float, default=200.0, metavar="N",
                   help="Force-mode targets above this (N) must produce force (default: %(default)s)")
    p.add_argument("--force-hold", type=float, default=150.0, metavar="MS",
                   help="how long the Force command must have held before the force is checked (default: %(default)s)")
    p.add_argument("--force-min", type=float, default=50.0, metavar="N",
                   help="reported force must exceed this (N) under a held Force command (default: %(default)s)")
    p.add_argument("--open-hold", type=float, default=300.0, metavar="MS",
                   help="how long the Open command must have held before the force is checked (default: %(default)s)")
    p.add_argument("--open-max", type=float, default=50.0, metavar="N",
                   help="reported force must stay below this (N) under a held Open command (default: %(default)s)")
    p.add_argument("--max-lag", type=float, default=150.0, metavar="MS",
                   help="largest allowed lag of the reported force behind the command (default: %(default)s)")
    p.add_argument("--lag-search", type=float, default=500.0, metavar="MS",
                   help="lags searched, 0..this in steps of the ACT cycle time (default: %(default)s)")
    p.add_argument("--no-e2e", action="store_true", help="do not check E2E checksums and alive counters")
    return p


def options_from_args(args: argparse.Namespace) -> Options:
    return Options(skip_start=args.skip_start, period_tol=args.period_tol / 100.0, max_gap_periods=args.max_gap_periods,
                   force_on=args.force_on, force_hold=args.force_hold / 1000.0, force_min=args.force_min,
                   open_hold=args.open_hold / 1000.0, open_max=args.open_max, max_lag=args.max_lag / 1000.0,
                   lag_search=args.lag_search / 1000.0, e2e=not args.no_e2e, channel=args.channel)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    opt = options_from_args(args)
    db = load_db_or_exit(args.dbc, "dct-check-upshift")
    try:
        frames, stats = candump.read_log(args.log, warn=sys.stderr)
    except OSError as exc:
        print(f"dct-check-upshift: cannot read {args.log}: {exc}", file=sys.stderr)
        return 2
    print(f"{args.log}: {stats.summary()}")
    out = analyse(db, frames, opt)
    print(render(out, opt))
    if args.json:
        try:
            Path(args.json).write_text(json.dumps(to_json(out, args.log, stats, opt), indent=2) + "\n")
        except OSError as exc:
            print(f"dct-check-upshift: cannot write {args.json}: {exc}", file=sys.stderr)
            return 2
    return 0 if out["pass"] else 1


if __name__ == "__main__":
    sys.exit(main())
