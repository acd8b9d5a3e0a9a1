"""Every scenario of tools/scenarios/ on a real vcan0 (issue 5), in real time and in
lockstep time, with fresh `plant` and `tcu` processes per run.

Real time: tools/scenarios/run-on-vcan.sh (dct-replay on the wall clock, DRV_Inputs timed by
the kernel's broadcast manager). Lockstep:
tests/lockstep_vcan.sh (`plant`/`tcu` --clock lockstep, dct-replay --clock lockstep as
their clock), every scenario twice on two vCPUs (where vcan gives no order across
senders): the two logs must be identical, byte for byte. Both run inside one VM each (tools/with-vcan0). A real-time scenario that
fails is run again, up to three runs (the emulated VM can still stall all processes at once for
tens of ms, which the TCU rightly reports as a lost message); a product fault fails
all three. Logs and summaries: out/scenarios/{realtime,lockstep}/.
"""
from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
OUT = Path(os.environ.get("DCT_SCENARIOS_OUT", REPO / "out" / "scenarios"))
SCENARIOS = sorted((REPO / "tools" / "scenarios").glob("*.yaml"))
NAMES = [p.stem for p in SCENARIOS]


def vm(script: str, out: Path, *args: str, smp: int = 2) -> subprocess.CompletedProcess:
    for b in ("tcu", "plant"):
        assert (REPO / "target" / "release" / b).exists(), "build first (cargo build --release --bins)"
    out.mkdir(parents=True, exist_ok=True)
    run = subprocess.run([str(REPO / "tools" / "with-vcan0"), "--smp", str(smp), "--", str(REPO / script), str(out), *args],
                         cwd=REPO, capture_output=True, text=True, timeout=1500)
    print(run.stdout)
    print(run.stderr[-3000:])
    return run


def passed(out: Path, name: str) -> bool:
    f = out / name
    return f.exists() and "expectations passed" in f.read_text() and "FAILED" not in f.read_text()


@pytest.fixture(scope="module")
def realtime() -> Path:
    out = OUT / "realtime"
    vm("tools/scenarios/run-on-vcan.sh", out, "auto", *map(str, SCENARIOS))
    for attempt in (2, 3):
        again = [p for p in SCENARIOS if not passed(out, f"{p.stem}.out")]
        if not again:
            break
        print(f"attempt {attempt}: running again: {[p.stem for p in again]}")
        for p in again:
            (out / f"{p.stem}.out").replace(out / f"{p.stem}.attempt{attempt - 1}.out")
        vm("tools/scenarios/run-on-vcan.sh", out, "auto", *map(str, again))
    return out


@pytest.fixture(scope="module")
def lockstep() -> Path:
    out = OUT / "lockstep"
    # Two vCPUs: the protocol must not depend on a global order of frames across
    # senders, which a multi-CPU vcan does not give (issue 11).
    vm("tests/lockstep_vcan.sh", out, "2", *map(str, SCENARIOS))
    return out


@pytest.mark.vcan
@pytest.mark.parametrize("name", NAMES)
def test_scenario_passes_in_real_time(realtime, name):
    out = (realtime / f"{name}.out").read_text()
    assert passed(realtime, f"{name}.out"), out


@pytest.mark.vcan
@pytest.mark.parametrize("name", NAMES)
def test_scenario_passes_in_lockstep(lockstep, name):
    out = (lockstep / f"{name}.1.out").read_text()
    assert passed(lockstep, f"{name}.1.out"), out + (lockstep / f"{name}.1.err").read_text()[-2000:]


@pytest.mark.vcan
@pytest.mark.parametrize("name", NAMES)
def test_two_lockstep_runs_give_identical_logs(lockstep, name):
    a = (lockstep / f"{name}.1.log").read_bytes()
    b = (lockstep / f"{name}.2.log").read_bytes()
    assert len(a) > 100_000, "the lockstep log is nearly empty"
    if a != b:
        la, lb = a.decode().splitlines(), b.decode().splitlines()
        first = next((i for i, (x, y) in enumerate(zip(la, lb)) if x != y), min(len(la), len(lb)))
        pytest.fail(f"logs differ from line {first + 1}: {la[first:first + 1]} vs {lb[first:first + 1]} "
                    f"({len(la)} and {len(lb)} lines)")
