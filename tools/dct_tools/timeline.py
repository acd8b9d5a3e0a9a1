"""Random driver timelines: what a careless driver does, as scenario files.

``random_timeline(seed)`` gives the text of a scenario file (the schema of
tools/scenarios/README.md) of a few seconds: selector changes among P R N D M,
R and N at speed and back, rapid toggling, throttle steps and ramps, the brake
(sometimes with the throttle still down), paddle taps (in M mostly, in D too),
grade steps and ramps.  The same seed gives the same text on every machine and
Python version (``random.Random`` seeded with an int, and only its ``random()``
and ``_randbelow``-based calls).  The files have no ``expect:`` block: they are
for checks that hold whatever the car does (two lockstep runs give the same
log; dct-sim and dct-replay send the same DRV_Inputs), not for the product's
behaviour.

    python -m dct_tools.timeline --out DIR [SEED...]    # DIR/random_NNN.yaml, default seeds 0..63

Why a generator and not files in tools/scenarios/: 64 files that nobody reads
would drown the hand-written ones, and a seed is a shorter name for a failure.
"""

from __future__ import annotations

import argparse
import random
import sys
from pathlib import Path
from typing import Any, Sequence

__all__ = ["SEEDS", "random_timeline", "file_name", "write", "drive_summary", "main"]

#: The seeds the tests use (tests/test_sim_scenarios.py, tests/test_scenarios_vcan.py).
SEEDS = range(64)
STEP = 0.01  # s: DRV_Inputs' cycle time; events fall on its grid
FORWARD = ("D", "M")


def file_name(seed: int) -> str:
    return f"random_{seed:03d}.yaml"


def _num(x: float) -> str:
    """A number as both YAML readers take it (tools/scenarios/README.md): 2, 0.5, -3.4."""
    s = f"{x:.2f}".rstrip("0").rstrip(".")
    return "0" if s in ("", "-0") else s


class _Driver:
    """The timeline being written, and what the driver has done so far."""

    def __init__(self, rng: random.Random, duration: float) -> None:
        self.rng, self.duration = rng, duration
        self.t = 0.0
        self.events: list[tuple[float, str]] = []  # (at, "key: value")
        self.selector = "P"
        self.throttle = 0.0
        self.req_free = 0.0  # when the next paddle request may start (rising edge rule)

    def at(self, dt: float) -> float | None:
        """Advances by dt (at least one step, on the step grid); None past the end."""
        t = round(self.t + max(dt, STEP), 2)
        if t > self.duration - 0.05:
            return None
        self.t = t
        return t

    def add(self, t: float, text: str) -> None:
        self.events.append((t, text))

    def select(self, t: float, pos: str) -> None:
        self.selector = pos
        self.add(t, f"selector: {pos}")

    def pedal(self, t: float, key: str, to: float, over: float | None) -> None:
        if key == "throttle":
            self.throttle = to
        self.add(t, f"{key}: {_num(to)}" if over is None else f"{key}: {{to: {_num(to)}, over: {_num(over)}}}")

    def paddle(self, t: float, way: str, hold: float) -> bool:
        if t < self.req_free:
            return False
        self.add(t, f"shift: {way}, hold: {_num(hold)}")
        # one cycle of None between two requests (the schema's rule), plus a margin
        self.req_free = round(t + hold + 2 * STEP, 2)
        return True


def _opening(d: _Driver) -> None:
    """Into a forward position (sometimes by way of R or N) and onto the throttle."""
    rng = d.rng
    for pos in rng.choice(((), ("R",), ("N",), ("R", "N"))):
        if (t := d.at(rng.uniform(0.05, 0.3))) is not None:
            d.select(t, pos)
    if (t := d.at(rng.uniform(0.1, 0.5))) is not None:
        d.select(t, rng.choice(FORWARD))
    if (t := d.at(rng.uniform(0.05, 0.4))) is not None:
        to = rng.choice((40, 60, 80, 100, 100))
        d.pedal(t, "throttle", to, None if rng.random() < 0.6 else round(rng.uniform(0.2, 1.0), 2))


def _action(d: _Driver, t: float) -> None:
    rng = d.rng
    kind = rng.choices(("mistake", "toggle", "selector", "throttle", "brake", "paddle", "grade"),
                       weights=(3, 2, 2, 4, 2, 4 if d.selector == "M" else 1, 1))[0]
    if kind == "mistake":
        # R or N moved to by mistake at speed, then back a moment later (issue 11)
        back = d.selector if d.selector in FORWARD else rng.choice(FORWARD)
        d.select(t, rng.choice(("R", "N")))
        if (t2 := d.at(rng.uniform(0.1, 0.8))) is not None:
            d.select(t2, back)
    elif kind == "toggle":
        # the lever rattled through several positions within a fraction of a second
        for i in range(rng.randint(2, 4)):
            if i and (t := d.at(rng.uniform(0.02, 0.2))) is None:
                return
            d.select(t, rng.choice([p for p in ("P", "R", "N", "D", "M") if p != d.selector]))
        if (t := d.at(rng.uniform(0.02, 0.2))) is not None:
            d.select(t, rng.choice(FORWARD))
    elif kind == "selector":
        d.select(t, rng.choices([p for p in ("P", "R", "N", "D", "M") if p != d.selector],
                                weights=[{"P": 1, "R": 2, "N": 2, "D": 3, "M": 3}[p]
                                         for p in ("P", "R", "N", "D", "M") if p != d.selector])[0])
    elif kind == "throttle":
        to = rng.choice((0, 0, 10, 25, 50, 75, 100, 100, float(rng.randint(0, 100))))
        d.pedal(t, "throttle", to, None if rng.random() < 0.5 else round(rng.uniform(0.1, 2.0), 2))
    elif kind == "brake":
        to = rng.choice((0, 20, 50, 100, float(rng.randint(0, 100))))
        if to and rng.random() < 0.5:
            d.pedal(t, "throttle", 0, None)  # foot off the throttle first (or not: both pedals)
        d.pedal(t, "brake", to, None if rng.random() < 0.6 else round(rng.uniform(0.1, 1.0), 2))
        if to and (t2 := d.at(rng.uniform(0.2, 1.0))) is not None:
            d.pedal(t2, "brake", 0, None)
    elif kind == "paddle":
        # one tap or a quick double tap, sometimes held long
        for i in range(rng.choice((1, 1, 2))):
            if i and (t := d.at(rng.uniform(0.05, 0.3))) is None:
                return
            if not d.paddle(t, rng.choice(("Up", "Up", "Down")), rng.choice((0.05, 0.1, 0.1, 0.3))):
                return
    else:
        to = float(rng.randint(-10, 10))
        d.pedal(t, "grade", to, None if rng.random() < 0.5 else round(rng.uniform(0.5, 2.0), 2))


def random_timeline(seed: int) -> str:
    """The scenario file (YAML text) of seed ``seed``: 4 to 6 s, no expectations."""
    rng = random.Random(seed)
    d = _Driver(rng, rng.choice((4.0, 4.5, 5.0, 5.5, 6.0)))
    grade = rng.choice((0, 0, 0, rng.randint(-8, 8)))
    _opening(d)
    while (t := d.at(rng.choice((rng.uniform(0.02, 0.3), rng.uniform(0.3, 1.2))))) is not None:
        _action(d, t)
    lines = [f"# A careless driver, seed {seed}: python -m dct_tools.timeline --out DIR {seed}",
             f"name: random_{seed:03d}",
             f"description: random driver timeline, seed {seed}",
             f"duration: {_num(d.duration)}",
             f"start: {{selector: P, grade: {_num(grade)}}}",
             "events:"]
    # merged per instant, in time order (the schema wants one key once per event)
    merged: dict[float, list[str]] = {}
    for at, text in d.events:
        keys = merged.setdefault(at, [])
        key = text.split(":", 1)[0]
        keys[:] = [k for k in keys if k.split(":", 1)[0] != key] + [text]
    if not merged:
        merged[0.0] = ["selector: P"]
    lines += [f"  - {{at: {_num(at)}, {', '.join(texts)}}}" for at, texts in sorted(merged.items())]
    return "\n".join(lines) + "\n"


def write(out: str | Path, seeds: Sequence[int] = SEEDS) -> list[Path]:
    """Writes ``out/random_NNN.yaml`` per seed; returns the paths in seed order."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for seed in seeds:
        p = out / file_name(seed)
        p.write_text(random_timeline(seed), encoding="utf-8")
        paths.append(p)
    return paths


def drive_summary(db: Any, frames: Sequence[Any]) -> str:
    """One line on what a recorded run did: gears visited (repeats merged), top speed, top engine speed."""
    from . import report

    a = report.analyse(db, frames)
    gears: list[str] = []
    for v in a.series["TCU_Status"].values:
        g = a.gear_name(int(v["TCU_GearActual"]))
        if not gears or gears[-1] != g:
            gears.append(g)
    speed = a.series["DCT_Status"].column("DCT_VehicleSpeed")
    rpm = a.series["ENG_Status"].column("ENG_Speed")
    return (f"gears {' '.join(gears) or '-'}; max {max(speed, default=0.0):.1f} km/h, "
            f"max engine {max(rpm, default=0.0):.0f} rpm; {a.fault_frames} fault frames")


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m dct_tools.timeline",
                                description="Write random careless-driver timelines as scenario files.")
    p.add_argument("seeds", nargs="*", type=int, metavar="SEED", help="seeds (default: 0..63, what the tests use)")
    p.add_argument("--out", required=True, help="directory for random_NNN.yaml")
    args = p.parse_args(argv)
    if any(s < 0 for s in args.seeds):
        print("timeline: seeds are whole numbers >= 0", file=sys.stderr)
        return 2
    try:
        for path in write(args.out, args.seeds or SEEDS):
            print(path)
    except OSError as exc:
        print(f"timeline: cannot write to {args.out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
