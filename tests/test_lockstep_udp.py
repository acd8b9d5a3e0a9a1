"""Lockstep time over python-can's udp_multicast bus: the breadth of the determinism
checks (issue 11), on the host at native speed.

`plant` and `tcu` with ``--iface udp_multicast:239.74.163.2 --clock lockstep`` and
python-can's own ``udp_multicast`` bus as their clock (``python -m
dct_tools.lockstep_many --interface udp_multicast``), fresh nodes per run, inside a
private network namespace with loopback only (``unshare --net``: multicast must not
leave the machine). Every scenario file of tools/scenarios/ and the 64 random driver
timelines of dct_tools.timeline run twice each. The two logs of each must be
identical, byte for byte; each scenario file meets its expectations, judged from its
log; and the dct-sim log of each random timeline is its lockstep log frame for frame,
but for the SIM_* frames. The runs use the driver's default batch of steps
(dct_tools.lockstep.BATCH); a few run again one step at a time (``--batch 1``) and
must give the same log, byte for byte.

These are separate processes on a real transport, as over vcan0, but without the
VM's emulated CPU: tests/test_scenarios_vcan.py runs the same checks on a real vcan0
for the scenario files and a slice of the seeds (the real-bus slice), this file for
all of them. Needs root (for ``unshare --net``); without it it skips, except under
CI=true, where it fails. Logs: out/lockstep-udp/.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from dct_tools import candump, load_db, lockstep, replay, scenario, timeline
from lockstep_logs import first_difference, sim_difference
import netns

REPO = Path(__file__).resolve().parents[1]
BIN_DIR = Path(os.environ.get("DCT_UDP_BIN_DIR", REPO / "target" / "release"))
SIM = Path(os.environ.get("DCT_SIM", REPO / "target" / "release" / "dct-sim"))
OUT = Path(os.environ.get("DCT_LOCKSTEP_UDP_OUT", REPO / "out" / "lockstep-udp"))
SCENARIOS = sorted((REPO / "tools" / "scenarios").glob("*.yaml"))
NAMES = [p.stem for p in SCENARIOS]
SEEDS = list(timeline.SEEDS)
GROUP = "239.74.163.2"
REPRODUCE = ("reproduce: .venv/bin/python -m dct_tools.timeline --out /tmp/rt {seed} && "
             "unshare --net sh -c 'ip link set lo up && ip route add 224.0.0.0/4 dev lo && "
             ".venv/bin/python -m dct_tools.lockstep_many /tmp/rt/out 2 /tmp/rt/random_{seed:03d}.yaml "
             "--interface udp_multicast' && cmp /tmp/rt/out/random_{seed:03d}.1.log /tmp/rt/out/random_{seed:03d}.2.log")



@dataclass
class Runs:
    out: Path
    timelines: dict[int, Path]  # seed -> its scenario file
    lines: list[str]  # lockstep_many's output, one line per run


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Runs:
    netns.require("lockstep over udp_multicast", BIN_DIR)
    OUT.mkdir(parents=True, exist_ok=True)
    for old in OUT.glob("*.log"):
        old.unlink()  # nothing may pass on an earlier run's logs
    files = dict(zip(SEEDS, timeline.write(tmp_path_factory.mktemp("timelines"), SEEDS)))
    cmd = netns.in_private_netns(
           sys.executable, "-m", "dct_tools.lockstep_many", str(OUT), "2",
           *map(str, SCENARIOS), *map(str, files.values()),
           "--interface", "udp_multicast", "--channel", GROUP, "--bin", str(BIN_DIR))
    t0 = time.monotonic()
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=1800)
    wall = time.monotonic() - t0
    print(p.stdout[-4000:])
    print(p.stderr[-3000:])
    lines = [line for line in p.stdout.splitlines() if line.startswith("lockstep: ")]
    # a figure for the reader, not a bound: wall time on a shared machine is no test
    print(f"lockstep over udp_multicast: {len(lines)} runs in {wall:.0f} s of wall time (exit {p.returncode})")
    return Runs(OUT, files, lines)


def _run_line(runs: Runs, name: str, k: int) -> str:
    return next((line for line in runs.lines if line.startswith(f"lockstep: {name} run {k}:")), "(no line)")


def _two_logs(runs: Runs, name: str) -> tuple[bytes, bytes]:
    logs = [runs.out / f"{name}.{k}.log" for k in (1, 2)]
    missing = [f"{p.name}: {_run_line(runs, name, k)}" for k, p in zip((1, 2), logs) if not p.exists()]
    assert not missing, f"{name}: no log {missing}"
    return logs[0].read_bytes(), logs[1].read_bytes()


@pytest.mark.parametrize("name", NAMES)
def test_a_scenario_file_meets_its_expectations_and_two_runs_give_identical_logs(runs, name):
    a, b = _two_logs(runs, name)
    assert a == b, f"{name}: the two lockstep logs over udp_multicast differ {first_difference(a, b)}"
    db = load_db()
    sc = scenario.load(REPO / "tools" / "scenarios" / f"{name}.yaml", db)
    frames, _ = candump.read_log(runs.out / f"{name}.1.log")
    res = replay.lockstep_result(db, sc, frames)
    lines = replay.summary(sc, res, str(runs.out / f"{name}.1.log"))
    print("\n".join(lines))
    assert res.outcomes, f"{name}: the scenario file has no expectations"
    assert res.passed, "\n".join(lines)


@pytest.mark.parametrize("seed", SEEDS, ids=[f"seed{s}" for s in SEEDS])
def test_a_random_timeline_gives_identical_logs_and_the_dct_sim_log(runs, tmp_path, seed):
    name = f"random_{seed:03d}"
    a, b = _two_logs(runs, name)
    frames, _ = candump.read_log(runs.out / f"{name}.1.log")
    print(f"seed {seed}: {len(frames)} frames; {timeline.drive_summary(load_db(), frames)}")
    assert len(frames) > 4000, f"seed {seed}: only {len(frames)} frames"
    assert a == b, f"seed {seed}: the two lockstep logs differ {first_difference(a, b)}; {REPRODUCE.format(seed=seed)}"
    if not os.access(SIM, os.X_OK):
        pytest.fail(f"{SIM} not built (cargo build --release --bins)")
    sim = tmp_path / "sim.log"
    p = subprocess.run([str(SIM), "scenario", str(runs.timelines[seed]), "--out", str(sim)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    diff, n = sim_difference(a.decode(), sim.read_text())
    assert n > 3000, f"seed {seed}: only {n} frames without SIM_*"
    assert diff is None, (f"seed {seed}: the lockstep log over udp_multicast (SIM_* frames left out) and the "
                          f"dct-sim log differ {diff}")


#: Run again one step at a time: a scenario file and two random timelines.
UNBATCHED = ["paper_upshift", "kickdown"]
UNBATCHED_SEEDS = SEEDS[:2]


@pytest.fixture(scope="module")
def unbatched(runs, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("unbatched")
    files = [REPO / "tools" / "scenarios" / f"{n}.yaml" for n in UNBATCHED] + [runs.timelines[s] for s in UNBATCHED_SEEDS]
    cmd = netns.in_private_netns(
           sys.executable, "-m", "dct_tools.lockstep_many", str(out), "1", *map(str, files),
           "--interface", "udp_multicast", "--channel", GROUP, "--bin", str(BIN_DIR), "--batch", "1")
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    print(p.stdout[-2000:])
    print(p.stderr[-2000:])
    return out


@pytest.mark.parametrize("name", UNBATCHED + [f"random_{s:03d}" for s in UNBATCHED_SEEDS])
def test_one_step_at_a_time_gives_the_batched_log(runs, unbatched, name):
    one = unbatched / f"{name}.1.log"
    assert one.exists(), f"{name}: no log with --batch 1"
    a, _ = _two_logs(runs, name)
    b = one.read_bytes()
    assert a == b, (f"{name}: the lockstep log with a batch of {lockstep.BATCH} steps and the one with --batch 1 "
                    f"differ {first_difference(a, b)}")
