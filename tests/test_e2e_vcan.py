"""End-to-end test on a real vcan0: two processes, python-can, candump, cantools.

`plant` and `tcu` run as two processes on vcan0 (inside a throwaway VM when this
kernel has no CAN: tools/with-vcan0), the python-can driver selects D and holds
25 % throttle, and `candump -L` records the bus. The log, decoded with cantools from
the same DBC, must show every message at its cycle time, the 1 -> 2 upshift through
Fill, Torque, Inertia and End, and commanded and reported clutch forces that agree.
The measurements are kept in out/e2e/ (check.json, check.txt) for the closing notes.
"""
import json
import os
import subprocess
from pathlib import Path

import pytest

from dct_tools import candump, load_db, upshift_check

REPO = Path(__file__).resolve().parents[1]
OUT = Path(os.environ.get("DCT_E2E_OUT", REPO / "out" / "e2e"))


@pytest.fixture(scope="module")
def e2e_log() -> Path:
    binaries = [REPO / "target" / "release" / b for b in ("tcu", "plant")]
    missing = [str(b) for b in binaries if not b.exists()]
    assert not missing, f"build first (cargo build --release): missing {missing}"
    OUT.mkdir(parents=True, exist_ok=True)
    log = OUT / "bus.log"
    if log.exists():
        log.unlink()
    run = subprocess.run(
        [str(REPO / "tools" / "with-vcan0"), "--", str(REPO / "tests" / "e2e_vcan.sh"), str(OUT)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=900,
    )
    print(run.stdout)
    print(run.stderr)
    assert run.returncode == 0, f"e2e run failed ({run.returncode}): {run.stderr[-2000:]}"
    assert log.exists() and log.stat().st_size > 0, "candump recorded nothing"
    return log


@pytest.fixture(scope="module")
def analysis(e2e_log: Path):
    db = load_db()
    frames, stats = candump.read_log(e2e_log)
    opt = upshift_check.Options()
    out = upshift_check.analyse(db, frames, opt)
    text = upshift_check.render(out, opt)
    (OUT / "check.txt").write_text(text + "\n")
    (OUT / "check.json").write_text(json.dumps(upshift_check.to_json(out, str(e2e_log), stats, opt), indent=2))
    print(text)
    return out


@pytest.mark.vcan
def test_every_message_at_its_cycle_time(analysis):
    names = {r.data["message"] for r in analysis["periods"]}
    assert names == {m.name for m in load_db().messages}
    for r in analysis["periods"]:
        assert r.passed, r.failures
        assert abs(r.data["median_ms"] - r.data["cycle_ms"]) <= 0.05 * r.data["cycle_ms"]
        assert r.data["max_gap_ms"] <= 3 * r.data["cycle_ms"]


@pytest.mark.vcan
def test_gear_goes_one_to_two_through_all_phases(analysis):
    u = analysis["upshift"]
    assert u.passed, u.failures
    assert list(u.data["phase_ms"]) == ["Fill", "Torque", "Inertia", "End"]
    assert all(ms > 0 for ms in u.data["phase_ms"].values())


@pytest.mark.vcan
def test_commanded_and_reported_forces_agree(analysis):
    for r in analysis["clutches"]:
        assert r.passed, r.failures
        assert r.data["lag_ms"] <= 150


@pytest.mark.vcan
def test_e2e_values_on_the_bus_are_correct(analysis):
    for r in analysis["frames"]:
        assert r.passed, r.failures
