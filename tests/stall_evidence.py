"""The retry rule of the vcan0 tests (issue 14): a run may be tried again only when the
stall probe, which is no part of the product, saw the machine stall during that run.

tools/stall-probe runs one thread per CPU, SCHED_FIFO 90 above every process of a run
(tests/vcan-common.sh: start_probe, stop_probe), and records each wake-up that came at
least 5 ms late. A product symptom (a lost-message DTC, a late frame, a silent bus) is
never evidence: a flaky detector would be retried away.

A stall counts when every CPU's thread was late over the same span, by STALL_MS or more
on one of them: the emulator stops all vCPUs at once, while a process can hold up only
its own CPU (a node hogging one makes the kernel's RT throttling stall that CPU's
real-time threads, the probe's among them: the probe's start line records the
throttling, and the all-CPUs rule keeps such a stall out). A probe that did not run
SCHED_FIFO gives no evidence at all.

STALL_MS: a wake-up this late means no process on that CPU could run for two cycles of
the fastest frames (10 ms). With the frame's own cycle on top, that is enough to make a
25 ms timeout expire or a 30 ms ("three periods") gap appear with no fault in the nodes.
Anything shorter cannot explain those failures, so it is no reason to run again.

Every retry is appended to the ledger (RETRIES, out/retries.log), which tools/test-all
prints as a banner at the end of the run.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

STALL_MS = 20.0
REPO = Path(__file__).resolve().parents[1]
RETRIES = Path(os.environ.get("DCT_RETRIES_LOG", REPO / "out" / "retries.log"))

_FIELD = re.compile(r"(\w+)=(\S+)")


@dataclass
class Late:
    cpu: int
    t: float  # s since the probe started
    late_ms: float


@dataclass
class Probe:
    """One probe file's records; ``error`` is set when it cannot count as evidence."""

    path: Path
    cpus: list[int] = field(default_factory=list)
    policy: str = ""
    rt_runtime_us: str = ""
    epoch: float | None = None  # gettimeofday s at t = 0
    late_ms_min: float | None = None  # the smallest delay it records (--late-ms)
    covered_s: float = 0.0  # the time every CPU's thread reported alive through
    wakeups: int = 0
    late: list[Late] = field(default_factory=list)
    error: str | None = None

    def stalls(self, t0: float | None = None, t1: float | None = None) -> list[Late]:
        """Wake-ups at least STALL_MS late whose span every other CPU's thread was late over
        too, within [t0, t1] on the wall clock when given."""
        def span(x: Late) -> tuple[float, float]:
            return x.t - x.late_ms / 1e3, x.t

        def on_all_cpus(x: Late) -> bool:
            a, b = span(x)
            return all(any(y.cpu == c and span(y)[0] <= b and span(y)[1] >= a for y in self.late)
                       for c in self.cpus if c != x.cpu)

        out = [x for x in self.late if x.late_ms >= STALL_MS and on_all_cpus(x)]
        if self.epoch is not None:
            if t0 is not None:
                out = [x for x in out if self.epoch + x.t >= t0]
            if t1 is not None:
                # the wake-up ends the stall, which began late_ms before it
                out = [x for x in out if self.epoch + x.t - x.late_ms / 1e3 <= t1]
        return out

    def summary(self, t0: float | None = None, t1: float | None = None) -> str:
        if self.error:
            return f"probe {self.path.name}: no evidence ({self.error})"
        worst = max(self.late, key=lambda x: x.late_ms, default=None)
        worst_s = f"{worst.late_ms:.1f} ms late (cpu {worst.cpu} at {worst.t:.2f} s)" if worst else "none >= 5 ms late"
        s = self.stalls(t0, t1)
        where = " in the judged window" if t0 is not None or t1 is not None else ""
        return (f"probe {self.path.name}: {len(self.cpus)} CPUs, {self.covered_s:.1f} s covered, {self.wakeups} wake-ups, "
                f"latest {worst_s}; {len(s)} stall(s) >= {STALL_MS:.0f} ms on every CPU{where}"
                + (": " + ", ".join(f"{x.late_ms:.0f} ms on cpu {x.cpu} at {x.t:.2f} s" for x in s[:5]) if s else ""))


def read(path: Path) -> Probe:
    p = Probe(Path(path))
    if not p.path.exists():
        p.error = "no probe file"
        return p
    alive: dict[int, tuple[float, int]] = {}
    for line in p.path.read_text(errors="replace").splitlines():
        kind, _, rest = line.partition(" ")
        f = dict(_FIELD.findall(rest))
        try:
            if kind == "start":
                p.cpus = [int(c) for c in f["cpus"].split(",")]
                p.epoch = float(f["epoch"])
                p.policy = f["policy"]
                p.rt_runtime_us = f.get("rt_runtime_us", "unknown")
                p.late_ms_min = float(f["late_ms"]) if "late_ms" in f else None
            elif kind == "late":
                p.late.append(Late(int(f["cpu"]), float(f["t"]), float(f["late_ms"])))
            elif kind == "alive":
                alive[int(f["cpu"])] = (float(f["t"]), int(f["wakeups"]))
            elif kind == "error":
                p.error = rest
        except (KeyError, ValueError):
            p.error = f"bad record {line!r}"
    if p.error is None and p.policy != "fifo":
        p.error = f"the probe ran at policy {p.policy or 'unknown'}, not SCHED_FIFO: its lateness may be the nodes' load"
    if p.error is None and (not p.cpus or not set(p.cpus) <= set(alive)):
        p.error = f"{len(alive)} of {len(p.cpus)} CPUs reported alive (the probe ran under 1 s or failed)"
    if alive:
        p.covered_s = min(t for t, _ in alive.values())
        p.wakeups = sum(n for _, n in alive.values())
    return p


def stalled(probe: Probe, t0: float | None = None, t1: float | None = None) -> bool:
    return probe.error is None and bool(probe.stalls(t0, t1))


def explains_gap(probe: Probe, a: float, b: float, cycle_ms: float) -> bool:
    """Whether a stall explains the gap from a to b (wall clock s) between two frames of a
    message sent every cycle_ms: it overlapped the gap and lasted at least the gap less
    one cycle (a sender stopped for the stall sends within a cycle of its end). A median
    period off its cycle is never explained: one stall moves it by a fraction of a frame."""
    if probe.error is not None or probe.epoch is None:
        return False
    need = max((b - a) * 1e3 - cycle_ms, STALL_MS)
    return any(x.late_ms >= need for x in probe.stalls(a, b))


def record_retry(test: str, attempt: int, why: str) -> None:
    RETRIES.parent.mkdir(parents=True, exist_ok=True)
    with RETRIES.open("a") as f:
        f.write(f"{test}: attempt {attempt} failed and was run again: {why}\n")
