"""The two log analysers agree: `dct-sim analyse LOG --json` (sim/src/analysis.rs) and
`python -m dct_tools.analysis LOG --json` (tools/dct_tools/analysis.py) on the same logs.

Logs: `dct-sim` runs of the default 1 -> 2 upshift at 25 % and 100 % throttle
(`--duration 11`, both plant models) and `dct-sim scenario FILE --out LOG` for every file
of tools/scenarios/; each analysed with the default options and with
`--t0 first-drv --skip-start 0.5 --jerk-fc 4`.  Then two synthetic logs for what the
runs never show (tools/tests/synthlog.py: epoch timestamps with jitter, a gap, a
retargeted shift, a ramping speed), the second cut inside a phase and with the lines the
readers must skip or count (remote, error, truncated, unknown and extended ids, a wrong
length, another channel, frames out of order).

What must agree:
  * the same field names at every level, the same strings, integers and booleans
    (shift list, from/to, completed/aborted, phase names, frame counts, gaps);
  * every time (shift and phase start/end/duration, gear change, t0, peak and largest
    gap instants) to 1e-9 s, the period figures to 1e-9 ms: both compute them from the
    same decimal log timestamps with the same subtractions, so they are exact today and
    the tolerance is only a margin for a harmless change of operation order;
  * the jerk peak and each shift's peak to 1e-6 relative: the jerk is a long IIR filter
    run both ways and a second difference scaled by fs^2 (10^4), where a different float
    operation order (libm's tan, a numpy or compiler change, an expression regrouped)
    moves the last bits by ~1e-12 relative; a definition change (corner frequency,
    resampling, initial conditions, the settle window) moves them by far more than 1e-6.

Needs target/release/dct-sim (`cargo build --release --bins`), or $DCT_SIM.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from dct_tools import candump, load_db

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tools" / "tests"))
import synthlog  # noqa: E402  (the synthetic-log helper of the Python tests)

SIM = Path(os.environ.get("DCT_SIM", REPO / "target" / "release" / "dct-sim"))
SCENARIOS = sorted((REPO / "tools" / "scenarios").glob("*.yaml"))
UPSHIFTS = [(model, th) for model in ("paper", "simple") for th in (25, 100)]
OPTIONS = {"default": [], "drv-skip-fc4": ["--t0", "first-drv", "--skip-start", "0.5", "--jerk-fc", "4"]}

TIME_TOL_S = 1e-9
PERIOD_TOL_MS = 1e-9
JERK_REL = 1e-6


@pytest.fixture(scope="module")
def sim():
    if not os.access(SIM, os.X_OK):
        pytest.skip(f"{SIM} not built (cargo build --release --bins, or set DCT_SIM)")
    return SIM


@pytest.fixture(scope="module")
def logs(sim, tmp_path_factory):
    """name -> log path, every log made once for all the option sets."""
    out = tmp_path_factory.mktemp("crosscheck")
    made = {}
    for model, th in UPSHIFTS:
        log = out / f"upshift_{model}_{th}.log"
        run = subprocess.run([str(sim), "--model", model, "--throttle", str(th), "--duration", "11", "--out", str(log)],
                             capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stderr
        made[log.stem] = log
    for path in SCENARIOS:
        log = out / f"{path.stem}.log"
        run = subprocess.run([str(sim), "scenario", str(path), "--out", str(log)],
                             capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stderr
        made[path.stem] = log
    made.update(synthetic_logs(out))
    return made


def synthetic_logs(out: Path) -> dict[str, Path]:
    db = load_db()
    status = db.get_message_by_name("TCU_Status")

    def retarget(t: float) -> dict:
        # To 3rd and back to 2nd in the middle of the Fill: two aborted shifts, then the 1 -> 2.
        return {"TCU_GearTarget": "Gear3"} if synthlog.SHIFT_AT + 0.05 <= t < synthlog.SHIFT_AT + 0.12 else {}

    frames = synthlog.make_frames(
        gap=("DCT_Status", 4.0, 5),
        overrides={
            "TCU_Status": retarget,
            "DCT_Status": lambda t: {"DCT_VehicleSpeed": min(80.0, 3.0 * t * t)},
        },
    )
    full = out / "synthetic.log"
    candump.write_log(full, frames)
    cut_at = synthlog.BASE + synthlog.SHIFT_AT + 0.3  # inside the Torque phase
    kept = [f for f in frames if f.timestamp < cut_at]
    ids = {m.frame_id for m in db.messages}
    unknown = next(i for i in range(1, 2048) if i not in ids)
    t = kept[len(kept) // 2].timestamp
    extra = [
        candump.Frame(t, "vcan0", unknown, False, b"\x01"),
        candump.Frame(t, "vcan0", status.frame_id, True, bytes(8)),  # extended: not the DBC's
        candump.Frame(t, "vcan0", status.frame_id, False, b"\x00\x01\x02"),  # wrong length
        candump.Frame(t, "vcan1", status.frame_id, False, bytes(8)),
        candump.Frame(kept[0].timestamp - 0.5, "vcan0", unknown, False, b""),  # out of order, first
    ]
    cut = out / "synthetic_cut.log"
    candump.write_log(cut, kept + extra)
    with cut.open("a") as fh:
        fh.write(f"({t:017.6f}) vcan0 {status.frame_id:03X}#R\n")  # remote
        fh.write(f"({t:017.6f}) vcan0 {candump.CAN_ERR_FLAG | 4:08X}#0000000000000000\n")  # error frame
        fh.write(f"({t:017.6f}) vcan0 {status.frame_id:03X}#00112\n")  # odd digits
        fh.write(f"({t:.2f}) vcan0 1")  # truncated last line
    return {"synthetic": full, "synthetic_cut": cut}


def rust(sim: Path, log: Path, opts: list[str]) -> dict:
    run = subprocess.run([str(sim), "analyse", str(log), *opts, "--json"], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


def python(log: Path, opts: list[str]) -> dict:
    run = subprocess.run([sys.executable, "-m", "dct_tools.analysis", str(log), *opts, "--json"],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


def close(a, b, *, abs_tol: float = 0.0, rel_tol: float = 0.0) -> bool:
    if a is None or b is None:
        return a is b
    return math.isclose(a, b, abs_tol=abs_tol, rel_tol=rel_tol)


def compare(where: str, py: dict, rs: dict, tolerances: dict[str, dict], errors: list[str]) -> None:
    """Same keys; values equal, or within the tolerance named for their key; lists of dicts item by item."""
    if set(py) != set(rs):
        errors.append(f"{where}: fields differ: python {sorted(py)}, rust {sorted(rs)}")
        return
    for key, pv in py.items():
        rv, here = rs[key], f"{where}.{key}"
        if isinstance(pv, list) and pv and isinstance(pv[0], dict):
            if len(pv) != len(rv):
                errors.append(f"{here}: {len(pv)} in python, {len(rv)} in rust")
                continue
            for i, (p, r) in enumerate(zip(pv, rv)):
                compare(f"{here}[{i}]", p, r, tolerances, errors)
        elif isinstance(pv, dict):
            compare(here, pv, rv, tolerances, errors)
        elif key in tolerances and isinstance(pv, float | int | None) and not isinstance(pv, bool):
            if not close(pv, rv, **tolerances[key]):
                errors.append(f"{here}: python {pv!r}, rust {rv!r}")
        elif pv != rv or type(pv) is not type(rv) and not {type(pv), type(rv)} <= {int, float}:
            errors.append(f"{here}: python {pv!r}, rust {rv!r}")


TOLERANCES = {
    **{k: {"abs_tol": TIME_TOL_S} for k in ("t0", "start_s", "end_s", "duration_s", "gear_changed_at_s",
                                             "peak_at_s", "max_gap_at_s")},
    **{k: {"abs_tol": PERIOD_TOL_MS} for k in ("median_ms", "p99_ms", "mean_ms", "max_gap_ms")},
    **{k: {"rel_tol": JERK_REL} for k in ("peak_mps3", "peak_jerk_mps3")},
}

NAMES = [f"upshift_{m}_{th}" for m, th in UPSHIFTS] + [p.stem for p in SCENARIOS]
CASES = [(n, o) for n in NAMES + ["synthetic", "synthetic_cut"] for o in OPTIONS] + [("synthetic_cut", "vcan0-only")]
OPTIONS["vcan0-only"] = ["--channel", "vcan0", "--t0", "first-drv"]


@pytest.mark.parametrize(("name", "opt"), CASES, ids=[f"{n}-{o}" for n, o in CASES])
def test_rust_and_python_analysers_agree(sim, logs, name, opt):
    log = logs[name]
    py, rs = python(log, OPTIONS[opt]), rust(sim, log, OPTIONS[opt])
    errors: list[str] = []
    compare(name, py, rs, TOLERANCES, errors)
    assert not errors, "\n".join(errors[:40])
    # Not a vacuous match: the figures exist.
    assert py["frames"] > 1000 and py["jerk"]["samples"] > 100 and py["periods"]
    assert all(p["median_ms"] is not None for p in py["periods"] if p["count"] > 10)
    if name.startswith("upshift"):
        assert any(s["completed"] and len(s["phases"]) == 4 for s in py["shifts"]), py["shifts"]
    if name == "synthetic":
        assert [s["aborted"] for s in py["shifts"]] == [True, True, False], py["shifts"]
    if name == "synthetic_cut":
        assert py["shifts"][-1]["end_s"] is None and py["shifts"][-1]["phases"][-1]["duration_s"] is None
        assert py["unknown_frames"] >= 2


def test_the_logs_exercise_shifts_of_every_kind(sim, logs):
    """The set of logs covers completed shifts, downshifts and more than one shift per log."""
    shifts = [s for name in NAMES for s in python(logs[name], [])["shifts"]]
    assert any(s["completed"] for s in shifts)
    assert any(s["to_raw"] < s["from_raw"] for s in shifts), "no downshift in any log"
    assert len(shifts) > len(NAMES)


def test_both_exit_2_for_a_log_that_cannot_be_read(sim, tmp_path):
    missing = str(tmp_path / "nope.log")
    rs = subprocess.run([str(sim), "analyse", missing, "--json"], capture_output=True, text=True, timeout=60)
    py = subprocess.run([sys.executable, "-m", "dct_tools.analysis", missing, "--json"],
                        capture_output=True, text=True, timeout=60)
    assert (rs.returncode, py.returncode) == (2, 2), (rs.stderr, py.stderr)
    assert "nope.log" in rs.stderr and not rs.stdout
