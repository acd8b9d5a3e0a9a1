"""The random driver timelines (dct_tools.timeline): one text per seed, valid files, and
over the 64 seeds the tests use, the careless things they are meant to cover."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys

import pytest

from dct_tools import load_db, scenario, timeline

STEP = 0.01


@pytest.fixture(scope="module")
def db():
    return load_db()


@pytest.fixture(scope="module")
def scenarios(db):
    return {s: scenario.loads(timeline.random_timeline(s), timeline.file_name(s), db) for s in timeline.SEEDS}


def samples(sc):
    """(t, selector, throttle, request) every DRV_Inputs cycle."""
    for n in range(int(round(sc.duration / STEP)) + 1):
        t = n * STEP
        v = sc.signals(t)
        yield t, v["DRV_Selector"], v["DRV_ThrottlePedal"], v["DRV_ShiftRequest"]


def test_a_seed_gives_the_same_text_in_another_process():
    here = hashlib.sha256("".join(timeline.random_timeline(s) for s in timeline.SEEDS).encode()).hexdigest()
    code = ("import hashlib; from dct_tools import timeline; print(hashlib.sha256(''.join("
            "timeline.random_timeline(s) for s in timeline.SEEDS).encode()).hexdigest())")
    # another hash seed: nothing may depend on set or dict order of strings
    env = dict(os.environ, PYTHONHASHSEED="12345")
    there = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert there.stdout.strip() == here
    assert timeline.random_timeline(7) == timeline.random_timeline(7)


def test_the_64_seeds_give_64_different_timelines():
    assert len(timeline.SEEDS) == 64
    assert len({timeline.random_timeline(s) for s in timeline.SEEDS}) == 64


def test_every_file_is_valid_short_and_has_no_expectations(scenarios):
    # loads() is dct_tools.scenario's own validation (ranges from the DBC, time order,
    # a None cycle between two requests); the fixture raised ScenarioError otherwise
    for seed, sc in scenarios.items():
        assert sc.name == f"random_{seed:03d}"
        assert 4.0 <= sc.duration <= 6.0, seed
        assert sc.expectations == [], seed
        assert len(sc.selector) >= 2, seed


def test_write_names_the_files_by_seed(tmp_path, db):
    paths = timeline.write(tmp_path, [3, 41])
    assert [p.name for p in paths] == ["random_003.yaml", "random_041.yaml"]
    assert paths[1].read_text() == timeline.random_timeline(41)
    assert scenario.load(paths[0], db).name == "random_003"


def test_cli_writes_the_seeds_given(tmp_path):
    run = subprocess.run([sys.executable, "-m", "dct_tools.timeline", "--out", str(tmp_path), "5"],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == str(tmp_path / "random_005.yaml")
    bad = subprocess.run([sys.executable, "-m", "dct_tools.timeline", "--out", str(tmp_path), "-1"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "seeds are whole numbers >= 0" in bad.stderr


def count(scenarios, pred) -> int:
    return sum(1 for sc in scenarios.values() if pred(sc))


def r_or_n_after_driving(sc) -> bool:
    """R or N selected after at least 1.5 s in D or M with the throttle at 40 % or more:
    the car is then at speed (about 20 km/h or more in 1st; the dct-sim runs of
    tests/test_sim_scenarios.py count the real speed)."""
    driven = 0.0
    for _, sel, thr, _ in samples(sc):
        if sel in ("R", "N") and driven >= 1.5:
            return True
        driven = driven + STEP if sel in ("D", "M") and thr >= 40 else (driven if sel in ("D", "M") else 0.0)
    return False


def paddle_in_m(sc) -> bool:
    return any(sel == "M" and req != "None" for _, sel, _, req in samples(sc))


def rapid_toggle(sc) -> bool:
    """Three selector changes within 0.5 s."""
    times = [t for t, _ in sc.selector]
    return any(b - a <= 0.5 for a, b in zip(times, times[2:]))


def test_the_seeds_cover_what_a_careless_driver_does(scenarios):
    got = {
        "R or N at speed": count(scenarios, r_or_n_after_driving),
        "paddle in M": count(scenarios, paddle_in_m),
        "paddle in D": count(scenarios, lambda sc: any(s == "D" and r != "None" for _, s, _, r in samples(sc))),
        "rapid toggling": count(scenarios, rapid_toggle),
        "P while moving off": count(scenarios, lambda sc: any(p == "P" for t, p in sc.selector if t > 1.0)),
        "throttle ramp": count(scenarios, lambda sc: any(s.t1 > s.t for s in sc.segments["throttle"])),
        "brake": count(scenarios, lambda sc: any(s.v1 > 0 for s in sc.segments["brake"])),
        "brake with throttle": count(scenarios, lambda sc: any(
            sc.value("brake", t) > 0 and thr > 0 for t, _, thr, _ in samples(sc))),
        "grade": count(scenarios, lambda sc: sc.start["grade"] != 0 or bool(sc.segments["grade"])),
    }
    print(got)
    # of 64 seeds; a little under what seeds 0..63 give today (17 31 7 42 22 50 29 12 34),
    # so that a change of the generator that drops one kind of mistake fails here
    need = {"R or N at speed": 16, "paddle in M": 28, "paddle in D": 6, "rapid toggling": 36,
            "P while moving off": 18, "throttle ramp": 44, "brake": 24, "brake with throttle": 10, "grade": 28}
    short = {k: f"{got[k]} < {n}" for k, n in need.items() if got[k] < n}
    assert not short, short
