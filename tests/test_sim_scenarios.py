"""Every scenario of tools/scenarios/ through `dct-sim scenario` (TCU, paper plant and the
scenario's driver in one process, virtual time), checked with the Python tools:

- the expectations of the file hold on the log (evaluated as `dct-replay` does: from
  the first DRV_Inputs frame up to the final one);
- the log's DRV_Inputs frames are byte for byte those `dct-replay --clock lockstep`
  would send for the file (its timeline, ramps sampled per 10 ms frame, the final
  frame with the foot off, E2E counter and CRC), so the Rust reader of scenario files
  and the Python one agree.

The same for the 64 random driver timelines (dct_tools.timeline, seeds 0..63), which
also run twice here: the two logs must be identical, byte for byte. (What is compared
with the lockstep replay is the DRV_Inputs frames, as for the scenario files; the rest
of the log, TCU and plant frames, is compared with a lockstep run over vcan0 in
tests/test_scenarios_vcan.py.)

Needs target/release/dct-sim (`cargo build --release --bins`), or $DCT_SIM.
"""
from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from dct_tools import candump, load_db, report, replay, scenario, timeline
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


def check_drv_inputs(db, path: Path, frames: list[candump.Frame]) -> None:
    """The log's DRV_Inputs frames are those dct-replay --clock lockstep sends for the file."""
    sc = scenario.load(path, db)
    msg = db.get_message_by_name(MESSAGE)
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


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_drv_inputs_are_those_of_the_lockstep_replay(sim, db, tmp_path, path):
    check_drv_inputs(db, path, run_sim(sim, path, tmp_path / f"{path.stem}.log"))


SEEDS = list(timeline.SEEDS)
REPRODUCE = ("reproduce: .venv/bin/python -m dct_tools.timeline --out /tmp/rt {seed} && "
             "for k in 1 2; do target/release/dct-sim scenario /tmp/rt/random_{seed:03d}.yaml --out /tmp/rt/$k.log; "
             "done && cmp /tmp/rt/1.log /tmp/rt/2.log")


@pytest.fixture(scope="module")
def random_runs(sim, tmp_path_factory):
    """seed -> (timeline file, log of run 1, log of run 2): two dct-sim runs each."""
    d = tmp_path_factory.mktemp("random")
    runs = {}
    for path, seed in zip(timeline.write(d, SEEDS), SEEDS):
        logs = [d / f"{path.stem}.{k}.log" for k in (1, 2)]
        for log in logs:
            run_sim(sim, path, log)
        runs[seed] = (path, *logs)
    return runs


def first_difference(a: bytes, b: bytes) -> str:
    la, lb = a.decode().splitlines(), b.decode().splitlines()
    i = next((i for i, (x, y) in enumerate(zip(la, lb)) if x != y), min(len(la), len(lb)))
    return (f"from line {i + 1}: {la[i] if i < len(la) else '(end)'} vs {lb[i] if i < len(lb) else '(end)'} "
            f"({len(la)} and {len(lb)} lines)")


@pytest.mark.parametrize("seed", SEEDS, ids=[f"seed{s}" for s in SEEDS])
def test_a_random_timeline_twice_in_dct_sim_gives_identical_logs(db, random_runs, seed):
    _, log1, log2 = random_runs[seed]
    a, b = log1.read_bytes(), log2.read_bytes()
    frames, _ = candump.read_log(log1)
    print(f"seed {seed}: {timeline.drive_summary(db, frames)}")
    assert len(frames) > 3000, f"seed {seed}: {len(frames)} frames"
    assert a == b, f"seed {seed}: the two dct-sim logs differ {first_difference(a, b)}; {REPRODUCE.format(seed=seed)}"


@pytest.mark.parametrize("seed", SEEDS, ids=[f"seed{s}" for s in SEEDS])
def test_a_random_timeline_drv_inputs_are_those_of_the_lockstep_replay(db, random_runs, seed):
    path, log1, _ = random_runs[seed]
    check_drv_inputs(db, path, candump.read_log(log1)[0])


def test_the_random_timelines_drive_r_and_n_at_speed_and_m_paddles_in_gear(db, random_runs):
    """Counted on the dct-sim logs: the car's own speed and gear, not the timeline's intent."""
    def raw(signal: str) -> dict[str, int]:
        return {str(v): int(k) for k, v in db.get_message_by_name(MESSAGE).get_signal_by_name(signal).choices.items()}

    sel, none = raw("DRV_Selector"), raw("DRV_ShiftRequest")["None"]
    at_speed = in_m = 0
    for seed, (_, log, _) in random_runs.items():
        a = report.analyse(db, candump.read_log(log)[0])
        prev, fast, paddle = None, False, False
        for t, v in zip(a.rel(MESSAGE), a.series[MESSAGE].values):
            s = int(v["DRV_Selector"])
            kmh = a.value_at("DCT_Status", "DCT_VehicleSpeed", t) or 0.0
            gear = a.gear_name(int(a.value_at("TCU_Status", "TCU_GearActual", t) or 0))
            fast |= s != prev and s in (sel["R"], sel["N"]) and kmh >= 20.0
            paddle |= s == sel["M"] and int(v["DRV_ShiftRequest"]) != none and gear.startswith("Gear")
            prev = s
        at_speed += fast
        in_m += paddle
    print(f"of {len(random_runs)} seeds: R or N moved to at 20 km/h or more in {at_speed}, "
          f"a paddle tap in M with a gear engaged in {in_m}")
    # seeds 0..63 give 29 and 28 today
    assert at_speed >= 20 and in_m >= 20, (at_speed, in_m)


def test_a_bad_file_is_exit_2_naming_file_line_and_field(sim, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: t\nduration: 5\nevents:\n  - {at: 1.0, throttle: 120}\n")
    run = subprocess.run([str(sim), "scenario", str(bad), "--out", str(tmp_path / "x.log")],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2
    assert f"{bad}:4: events[0].throttle: expected a number 0..100, got 120" in run.stderr
