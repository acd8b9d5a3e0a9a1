"""Every scenario of tools/scenarios/ through `dct-sim scenario` (TCU, paper plant and the
scenario's driver in one process, virtual time), checked with the Python tools:

- the expectations of the file hold on the log (evaluated as `dct-replay` does: from
  the first DRV_Inputs frame up to the final one);
- the log's DRV_Inputs frames are byte for byte those `dct-replay --clock lockstep`
  would send for the file (its timeline, ramps sampled per 10 ms frame, the final
  frame with the foot off, E2E counter and CRC), so the Rust reader of scenario files
  and the Python one agree.

Needs target/release/dct-sim (`cargo build --release --bins`), or $DCT_SIM.
"""
from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from dct_tools import candump, load_db, report, replay, scenario
from dct_tools.drive import MESSAGE, E2ESender, Stats

REPO = Path(__file__).resolve().parents[1]
SIM = Path(os.environ.get("DCT_SIM", REPO / "target" / "release" / "dct-sim"))
SCENARIOS = sorted((REPO / "tools" / "scenarios").glob("*.yaml"))


@pytest.fixture(scope="module")
def db():
    return load_db()


@pytest.fixture(scope="module")
def sim():
    if not os.access(SIM, os.X_OK):
        pytest.skip(f"{SIM} not built (cargo build --release --bins, or set DCT_SIM)")
    return SIM


def run_sim(sim: Path, path: Path, out: Path) -> list[candump.Frame]:
    run = subprocess.run([str(sim), "scenario", str(path), "--out", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout.count("\n") == 1 and path.stem in run.stdout, run.stdout
    frames, stats = candump.read_log(out)
    assert frames, f"empty log from {path.name}"
    return frames


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_expectations_hold_on_the_dct_sim_log(sim, db, tmp_path, path):
    sc = scenario.load(path, db)
    frames = run_sim(sim, path, tmp_path / f"{path.stem}.log")
    window, t0 = replay.evaluation_window(db, frames)
    outcomes = scenario.evaluate(sc.expectations, report.analyse(db, window, t0=t0))
    failed = [o.line() for o in outcomes if not o.passed]
    assert outcomes and not failed, "\n".join(failed)


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_drv_inputs_are_those_of_the_lockstep_replay(sim, db, tmp_path, path):
    sc = scenario.load(path, db)
    msg = db.get_message_by_name(MESSAGE)
    frames = run_sim(sim, path, tmp_path / f"{path.stem}.log")
    drv = [f for f in frames if f.arbitration_id == msg.frame_id and not f.is_extended]
    # dct_tools.lockstep.run with the default 10 ms step: frame n at t = n * step,
    # the final values at the last step, round(duration / step).
    step = msg.cycle_time / 1000.0
    last = int(round(sc.duration / step))
    enc = E2ESender(None, db, Stats())
    assert len(drv) == last + 1
    for n, f in enumerate(drv):
        t = n * step
        values = replay.final_values(sc, t) if n == last else sc.signals(t)
        want = enc.encode(values, n % 15)
        assert abs(f.timestamp - t) < 1e-6, f"frame {n} at {f.timestamp}"
        assert f.data == want, f"frame {n} (t = {t:.2f} s): {f.data.hex()} != {want.hex()} ({values})"


def test_a_bad_file_is_exit_2_naming_file_line_and_field(sim, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: t\nduration: 5\nevents:\n  - {at: 1.0, throttle: 120}\n")
    run = subprocess.run([str(sim), "scenario", str(bad), "--out", str(tmp_path / "x.log")],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2
    assert f"{bad}:4: events[0].throttle: expected a number 0..100, got 120" in run.stderr
