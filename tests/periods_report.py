"""The report of tools/bench-periods: every node's cyclic periods against a reference that the
kernel's broadcast manager sent on the same bus in the same run, and each node's CPU use.

Issue 15 asks that TCU_ClutchCmd's and ACT1_Status's p99 and largest gap be at most the
reference's, measured in the same run: the reference (dct_tools.reference) is a 10 ms frame sent
from a kernel timer, so its periods are what the machine itself achieves, and a ratio above 1 is
the node's own lateness. It also asks that on the host clock the plant's status frames hold a
median within 1 % of 10 ms (HOST_MEDIAN_TOL). Nothing here asserts a figure on its own
(tests/test_periods_report.py tests the arithmetic); the report says which ratios are above 1.

    periods_report.py RUN_DIR NAME [RUN_DIR NAME ...]   (each RUN_DIR from tests/e2e_vcan.sh
                                                         with DCT_E2E_REFERENCE=1)
        exit status 1 when a run's judged ratio is above 1
    periods_report.py --bench RUN_DIR NAME ... HOST_RUN_DIR NAME   (tools/bench-periods)
        the last run on the host clock: exit status 1 when no other run has every judged
        ratio at most 1, or when the host-clock run's plant medians are off by more than 1 %
"""
from __future__ import annotations

import functools
import sys
from dataclasses import dataclass
from pathlib import Path

import stall_evidence
from dct_tools import analysis, candump, load_db
from dct_tools.reference import DEFAULT_ID

#: The messages issue 15 judges, one per node that sends cyclic status.
JUDGED = ("TCU_ClutchCmd", "ACT1_Status")
Late = stall_evidence.Late
HOST_MEDIAN_TOL = 0.01  # issue 15: the plant's status frames' median within 1 % of their cycle
SKIP_S = 2.0  # after the last stream's first frame: start-up left out, as tests/test_e2e_vcan.py


@dataclass
class Periods:
    name: str
    cycle_ms: float
    count: int
    median_ms: float
    p99_ms: float
    max_gap_ms: float
    max_gap_at: float  # the log's time (s, as candump wrote it) where the largest gap starts


def window_periods(frames, db, reference_id: int = DEFAULT_ID, skip_s: float = SKIP_S) -> tuple[Periods, list[Periods]]:
    """(the reference's periods, every cyclic DBC message's), all over one window: from `skip_s`
    after the last of these streams started to the first of them ending, so that a stall or a
    busy start-up weighs on all of them alike."""
    by_id: dict[int, list[float]] = {}
    for f in frames:
        by_id.setdefault(f.arbitration_id, []).append(f.timestamp)
    if reference_id not in by_id:
        raise ValueError(f"no reference frame 0x{reference_id:X} in the log (was DCT_E2E_REFERENCE=1 set?)")
    cyclic = [m for m in db.messages if m.cycle_time and m.frame_id in by_id]
    streams = [by_id[reference_id]] + [by_id[m.frame_id] for m in cyclic]
    start = max(s[0] for s in streams) + skip_s
    end = min(s[-1] for s in streams)
    if end - start < 1.0:
        raise ValueError(f"the streams overlap for {max(end - start, 0):.2f} s only")

    def periods(name: str, cycle_ms: float, times: list[float]) -> Periods:
        ps = analysis.period_stats([t for t in times if start <= t <= end])
        if ps.median is None:
            raise ValueError(f"{name}: too few frames in the window")
        return Periods(name, cycle_ms, ps.kept, 1e3 * ps.median, 1e3 * ps.p99, 1e3 * ps.max_gap, ps.max_gap_at)

    ref = periods("reference", 10.0, by_id[reference_id])
    return ref, [periods(m.name, float(m.cycle_time), by_id[m.frame_id]) for m in cyclic]


@dataclass
class CpuUse:
    per_cent: float  # of one core, between the two samples
    major_faults: int  # page reads from disk between them, each one stops the process


def cpu_use(run: Path) -> dict[str, CpuUse]:
    """Each process's use between tests/vcan-common.sh's two cpu_sample."""
    def read(p: Path) -> dict[str, tuple[float, float, int]]:
        out = {}
        for line in p.read_text().splitlines() if p.exists() else []:
            name, cpu, up, *majflt = line.split()
            out[name] = (float(cpu), float(up), int(majflt[0]) if majflt else 0)
        return out

    a, b = read(run / "cpu.start"), read(run / "cpu.end")
    return {n: CpuUse(100.0 * (b[n][0] - a[n][0]) / (b[n][1] - a[n][1]), b[n][2] - a[n][2])
            for n in a if n in b and b[n][1] > a[n][1]}


def machine_late(probe: stall_evidence.Probe, t0: float, t1: float) -> Late | None:
    """The stall probe's latest wake-up (tools/stall-probe, SCHED_FIFO 90 above the nodes, no
    part of the product) between the log times t0 and t1, if it recorded one: a late frame
    beside it was held up by the machine, not by its node."""
    if probe.error or probe.epoch is None:
        return None
    # a wake-up at t that was late_ms late means the CPU was taken from late_ms before t
    near = [x for x in probe.late if probe.epoch + x.t >= t0 and probe.epoch + x.t - x.late_ms / 1e3 <= t1]
    return max(near, key=lambda x: x.late_ms, default=None)


@functools.cache
def dbc():
    """The CAN matrix, loaded once per report (every run and the host-clock check need it)."""
    return load_db()


def run_lines(name: str, run: Path) -> tuple[list[str], bool]:
    """The markdown of one run, and whether every judged ratio is at most 1."""
    lines, ok, _, _ = run_report(name, run)
    return lines, ok


def plant_medians_hold(msgs: list[Periods], db) -> tuple[bool, list[str]]:
    """Whether every cyclic status frame of the plant has its median within HOST_MEDIAN_TOL of its
    cycle, and the line that says so."""
    plant = [m for m in msgs if "PLANT" in db.get_message_by_name(m.name).senders]
    off = [m for m in plant if abs(m.median_ms / m.cycle_ms - 1.0) > HOST_MEDIAN_TOL]
    worst = max(plant, key=lambda m: abs(m.median_ms / m.cycle_ms - 1.0), default=None)
    if worst is None:
        return False, ["No status frame of the plant in the log.", ""]
    return not off, [f"The plant's {len(plant)} cyclic frames' medians are within {100 * HOST_MEDIAN_TOL:g} % of their "
                     f"cycles: {'yes' if not off else 'no, ' + ', '.join(m.name for m in off)} (furthest: {worst.name} "
                     f"{worst.median_ms:.3f} ms over {worst.cycle_ms:g}).", ""]


def upshift_done(run: Path) -> str:
    """When the TCU's events file says the 1 -> 2 upshift ended (its End phase), or that it did not."""
    import json

    try:
        for line in (run / "tcu.events").read_text().splitlines():
            e = json.loads(line)
            if e.get("event") == "PhaseChanged" and e.get("phase") == "End" and e.get("gear_target") == 2:
                return f"the 1 -> 2 upshift reached its end phase {e['t']:.2f} s after the TCU started"
    except (OSError, ValueError) as exc:
        return f"no TCU events to tell whether the upshift happened ({exc})"
    return "the 1 -> 2 upshift did not happen"


SUMMARY_HEADER = ["| run | reference: p99 / largest gap [ms] | " + " | ".join(
    f"{n}: p99 / largest gap [ms] (ratios)" for n in JUDGED) + " | stall probe's latest wake-up in those gaps [ms] | "
    "CPU use: plant / tcu / candump [% of one CPU] |", "|---|---|" + "---|" * len(JUDGED) + "---|---|"]


def run_report(name: str, run: Path) -> tuple[list[str], bool, list[Periods], str]:
    """run_lines, every message's periods, and the run's row of the summary (SUMMARY_HEADER)."""
    db = dbc()
    frames, _ = candump.read_log(run / "bus.log")
    ref, msgs = window_periods(frames, db)
    cpu = cpu_use(run)
    lines = [f"{name}: reference 0x{DEFAULT_ID:X} (kernel broadcast manager, 10 ms) median {ref.median_ms:.3f} / "
             f"p99 {ref.p99_ms:.3f} / largest gap {ref.max_gap_ms:.3f} ms over {ref.count} frames.", "",
             "| message | cycle [ms] | median [ms] | p99 [ms] | largest gap [ms] | p99 / reference's | largest gap / reference's |",
             "|---|---|---|---|---|---|---|"]
    ok = True
    cells = [name, f"{ref.p99_ms:.3f} / {ref.max_gap_ms:.3f}"]
    for m in msgs:
        scale = m.cycle_ms / ref.cycle_ms  # a 20 ms message against twice the reference's period
        rp, rg = m.p99_ms / (ref.p99_ms * scale), m.max_gap_ms / (ref.max_gap_ms * scale)
        mark = " **judged**" if m.name in JUDGED else ""
        if m.name in JUDGED and (rp > 1.0 or rg > 1.0):
            ok = False
        lines.append(f"| {m.name}{mark} | {m.cycle_ms:g} | {m.median_ms:.3f} | {m.p99_ms:.3f} | {m.max_gap_ms:.3f} | "
                     f"{rp:.3f} | {rg:.3f} |")
    for n in JUDGED:
        m = next((m for m in msgs if m.name == n), None)
        if m is None:
            raise ValueError(f"no {n} in the log")
        cells.append(f"{m.p99_ms:.3f} / {m.max_gap_ms:.3f} ({m.p99_ms / ref.p99_ms:.3f}, {m.max_gap_ms / ref.max_gap_ms:.3f})")
    lines.append("")
    probe_cells = []
    probe = stall_evidence.read(run / "e2e.probe")
    for m in msgs:
        if m.name not in JUDGED or m.max_gap_ms <= ref.max_gap_ms * m.cycle_ms / ref.cycle_ms:
            continue
        x = machine_late(probe, m.max_gap_at, m.max_gap_at + m.max_gap_ms / 1e3)
        t = m.max_gap_at - frames[0].timestamp
        lines.append(f"{m.name}'s largest gap ({m.max_gap_ms:.3f} ms), at {t:.3f} s into the log: " + (
            f"within it the stall probe (SCHED_FIFO 90, above the nodes) woke {x.late_ms:.2f} ms late on CPU {x.cpu}."
            if x else f"the stall probe recorded no delay within it (it records delays >= {probe.late_ms_min} ms)."))
        probe_cells.append(f"{m.name.split('_')[0]}: {x.late_ms:.2f}" if x else f"{m.name.split('_')[0]}: none")
    if lines[-1]:
        lines.append("")
    if cpu:
        lines.append("CPU use from 1 s after each start to the drive's end (/proc/PID/stat, per cent of one of the "
                     "VM's emulated CPUs): " + ", ".join(f"{n} {v.per_cent:.1f} %" for n, v in sorted(cpu.items())) + "; "
                     "major page faults in that time: " + ", ".join(f"{n} {v.major_faults}" for n, v in sorted(cpu.items()))
                     + ".")
        lines.append("")
    cells.append(", ".join(probe_cells) or "(no judged gap above the reference's)")
    cells.append(" / ".join(f"{cpu[n].per_cent:.1f}" if n in cpu else "-" for n in ("plant", "tcu", "candump")))
    return lines, ok, msgs, "| " + " | ".join(cells) + " |"


def main(argv: list[str]) -> int:
    bench = bool(argv) and argv[0] == "--bench"
    argv = argv[1:] if bench else argv
    if not argv or len(argv) % 2 or (bench and len(argv) < 4):
        print(__doc__, file=sys.stderr)
        return 2
    pairs = list(zip(argv[::2], argv[1::2]))
    lines: list[str] = []
    oks: list[bool] = []
    rows: list[str] = []
    verdicts: list[str] = []
    host_ok = True
    for i, (run, name) in enumerate(pairs):
        try:
            more, ok, msgs, row = run_report(name, Path(run))
            rows.append(row)
            if bench and i == len(pairs) - 1:
                host_ok, said = plant_medians_hold(msgs, dbc())
                verdicts += [f"On the host clock: {said[0][0].lower()}{said[0][1:]}", f"On the host clock "
                             f"{upshift_done(Path(run))}."]
        except (OSError, ValueError) as exc:
            more, ok, host_ok = [f"{name}: no figures: {exc}", ""], False, host_ok and not (bench and i == len(pairs) - 1)
        lines += more
        oks.append(ok)
    if not bench:
        print("\n".join(lines))
        return 0 if all(oks) else 1
    judged = oks[:-1]
    lines += ["Summary (ratios to the reference's p99 and largest gap in the same run):", ""] + SUMMARY_HEADER + rows + [""]
    lines.append(f"TCU_ClutchCmd's and ACT1_Status's p99 and largest gap at most the reference's: in {sum(judged)} of "
                 f"{len(judged)} runs on the instruction-count clock.")
    lines += verdicts
    print("\n".join(lines))
    return 0 if any(judged) and host_ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
