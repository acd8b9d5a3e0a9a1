"""Scenario files: the timeline they describe, schema errors that name file:line: field, expectations."""

from __future__ import annotations

from pathlib import Path

import pytest
import synthlog

from dct_tools import load_db, report, scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


@pytest.fixture(scope="module")
def db():
    return load_db()


GOOD = """\
name: t
duration: 10
start: {grade: 2}
events:
  - {at: 0.5, selector: D}
  - {at: 1.0, throttle: 20}
  - {at: 2.0, throttle: {to: 60, over: 2.0}}
  - {at: 3.0, throttle: {to: 0, over: 1.0}}
  - {at: 5.0, shift: Up}
  - {at: 6.0, shift: Down, hold: 0.3}
  - {at: 7.0, brake: 30, grade: -4.2}
"""


def test_timeline(db):
    sc = scenario.loads(GOOD, "good.yaml", db)
    s = sc.signals
    assert s(0.0)["DRV_Selector"] == "P" and s(0.49)["DRV_Selector"] == "P" and s(0.5)["DRV_Selector"] == "D"
    assert s(0.99)["DRV_ThrottlePedal"] == 0 and s(1.0)["DRV_ThrottlePedal"] == 20
    assert s(2.5)["DRV_ThrottlePedal"] == pytest.approx(30.0)  # 20 -> 60 over 2 s, a quarter in
    # The second ramp starts from where the first was cut off (40 % at 3 s) and ends at 0 at 4 s.
    assert s(3.0)["DRV_ThrottlePedal"] == pytest.approx(40.0)
    assert s(3.5)["DRV_ThrottlePedal"] == pytest.approx(20.0)
    assert s(4.5)["DRV_ThrottlePedal"] == 0
    assert [s(t)["DRV_ShiftRequest"] for t in (4.99, 5.0, 5.09, 5.1, 6.0, 6.29, 6.3)] == ["None", "Up", "Up", "None", "Down", "Down", "None"]
    assert s(6.9)["DRV_RoadGrade"] == 2 and s(7.0)["DRV_RoadGrade"] == pytest.approx(-4.2) and s(7.0)["DRV_BrakePedal"] == 30


def test_shipped_scenarios_load(db):
    files = sorted(SCENARIOS.glob("*.yaml"))
    names = {f.stem for f in files}
    assert {"paper_upshift", "full_throttle_launch", "kickdown", "manual_paddles", "stop_and_go", "hill_start"} <= names
    for f in files:
        sc = scenario.load(f, db)
        assert sc.expectations and sc.duration > 0, f
    hill = scenario.load(SCENARIOS / "hill_start.yaml", db)
    assert hill.signals(0.0)["DRV_RoadGrade"] == 8


BASE = "name: t\nduration: 5\nevents:\n  - {at: 0.5, selector: D}\n"


@pytest.mark.parametrize("extra, expected", [
    ("  - at: 1.0\n    throttle: abc\n", "x.yaml:6: events[1].throttle: expected a number 0..100, got 'abc'"),
    ("  - {at: 1.0, throttle: 120}\n", "x.yaml:5: events[1].throttle: expected a number 0..100, got 120"),
    ("  - {at: 1.0, grade: 30}\n", "x.yaml:5: events[1].grade: expected a number -25.6..25.4, got 30"),
    ("  - {at: 1.0, thrttle: 5}\n", "x.yaml:5: events[1].thrttle: unknown field (expected one of at, throttle"),
    ("  - {throttle: 5}\n", "x.yaml:5: events[1]: missing field 'at'"),
    ("  - {at: 0.2, throttle: 5}\n", "x.yaml:5: events[1].at: 0.2 s is before the previous event's 0.5 s"),
    ("  - {at: 9, throttle: 5}\n", "x.yaml:5: events[1].at: expected a number 0..5, got 9"),
    ("  - {at: 1, selector: X}\n", "x.yaml:5: events[1].selector: expected one of P R N D M, got 'X'"),
    ("  - {at: 1, throttle: {to: 50}}\n", "x.yaml:5: events[1].throttle: missing field 'over'"),
    ("  - {at: 1, throttle: {to: 50, over: 0}}\n", "x.yaml:5: events[1].throttle.over: expected a number > 0, got 0"),
    ("  - {at: 1, shift: Sideways}\n", "x.yaml:5: events[1].shift: expected one of Up Down, got 'Sideways'"),
    ("  - {at: 1, shift: Up}\n  - {at: 1.1, shift: Up}\n", "x.yaml:6: events[2].shift: starts at 1.1 s, less than two cycles"),
    ("  - {at: 1, hold: 0.2}\n", "x.yaml:5: events[1].hold: only goes with 'shift'"),
    ("  - {at: 1, shift: Up, hold: 0.01}\n", "x.yaml:5: events[1].hold: 0.01 s is less than two cycles (20 ms)"),
    ("  - {at: 1}\n", "x.yaml:5: events[1]: no action"),
    ("expect:\n  gear_reached: {gear: 9, before: 3}\n", "x.yaml:6: expect.gear_reached.gear: expected a gear (0..7 or one of None Gear1"),
    ("expect:\n  gear_at: [{t: 1, gear: 1}, {t: x, gear: 1}]\n", "x.yaml:6: expect.gear_at[1].t: expected a number >= 0, got 'x'"),
    ("expect:\n  no_tcu_fault: yes please\n", "x.yaml:6: expect.no_tcu_fault: expected true or false, got 'yes please'"),
    ("expect:\n  engine_rpm_band: [800]\n", "x.yaml:6: expect.engine_rpm_band: expected [low, high] in rpm, got 1 values"),
    ("expect:\n  shift_count: 1.5\n", "x.yaml:6: expect.shift_count: expected a whole number >= 0, got 1.5"),
    ("expect:\n  top_speed: 3\n", "x.yaml:6: expect.top_speed: unknown field"),
    ("duration: 7\n", "x.yaml:5: duration: given twice"),
    ("  - {at: 1, throttle: [1, 2}\n", "x.yaml:5: not valid YAML"),
])
def test_schema_errors_name_file_line_and_field(db, extra, expected):
    with pytest.raises(scenario.ScenarioError) as exc:
        scenario.loads(BASE + extra, "x.yaml", db)
    msg = str(exc.value)
    assert msg.startswith(expected), msg
    assert "\n" not in msg


def test_missing_top_level_fields(db):
    with pytest.raises(scenario.ScenarioError, match=r"^x.yaml:1: missing field 'duration'$"):
        scenario.loads("name: t\nevents: []\n", "x.yaml", db)
    with pytest.raises(scenario.ScenarioError, match=r"^x.yaml: empty file$"):
        scenario.loads("", "x.yaml", db)
    with pytest.raises(scenario.ScenarioError, match=r"^x.yaml:2: duration: expected a number > 0, got -1$"):
        scenario.loads("name: t\nduration: -1\nevents: []\n", "x.yaml", db)


def test_unreadable_file(tmp_path, db):
    with pytest.raises(scenario.ScenarioError, match="nope.yaml: cannot read"):
        scenario.load(tmp_path / "nope.yaml", db)


# --------------------------------------------------------------------------- expectations


def outcomes(db, expect: str, frames=None):
    sc = scenario.loads(BASE + "expect:\n" + expect, "e.yaml", db)
    a = report.analyse(db, frames if frames is not None else synthlog.make_frames())
    return [(o.passed, o.detail) for o in scenario.evaluate(sc.expectations, a)]


# The synthetic log: gear 1 from 0.6 s, the 1 -> 2 shift from 3.0 s (gear 2 at 3.6 s),
# 10 km/h throughout, engine 800 rpm until 1.0 s, then 2000 rpm.
@pytest.mark.parametrize("expect, passed", [
    ("  no_tcu_fault: true\n", True),
    ("  gear_reached: {gear: 2, before: 4.0}\n", True),
    ("  gear_reached: {gear: 2, before: 3.5}\n", False),
    ("  gear_reached: {gear: Gear3, before: 6}\n", False),
    ("  gear_at: {t: 2.0, gear: 1}\n", True),
    ("  gear_at: {t: 5.0, gear: 1}\n", False),
    ("  gear_sequence: [1, 2]\n", True),
    ("  gear_sequence: [1, 2, 3]\n", False),
    ("  shift_count: 1\n", True),
    ("  shift_count: {min: 2}\n", False),
    ("  max_vehicle_kmh: 12\n", True),
    ("  max_vehicle_kmh: 9\n", False),
    ("  min_vehicle_kmh_at: {t: 5, kmh: 10}\n", True),
    ("  min_vehicle_kmh_at: {t: 5, kmh: 10.5}\n", False),
    ("  engine_rpm_band: [700, 2100]\n", True),
    ("  engine_rpm_band: [900, 2100]\n", False),  # 800 rpm in gear 1 between 0.6 and 1.0 s
    ("  upshift: {after: 2.9, before: 3.1}\n", True),
    ("  upshift: {after: 3.1, before: 5}\n", False),
    ("  downshift: {after: 0, before: 6}\n", False),
])
def test_expectations_on_synthetic_log(db, expect, passed):
    (got, detail), = outcomes(db, expect)
    assert got is passed, detail


def test_expectation_details(db):
    (ok, detail), = outcomes(db, "  gear_reached: {gear: 2, before: 3.5}\n")
    assert not ok and detail.startswith("reached at 3.6")
    (ok, detail), = outcomes(db, "  engine_rpm_band: [900, 2100]\n")
    assert detail == "800..2000 rpm"


def test_fault_fails_no_tcu_fault(db):
    frames = synthlog.make_frames(overrides={"TCU_Status": lambda t: {"TCU_FaultActive": 1 if 2.0 <= t < 2.05 else 0}})
    (ok, detail), = outcomes(db, "  no_tcu_fault: true\n", frames)
    assert not ok and detail.startswith("5 frames with TCU_FaultActive=1, first at 2.0")


def _jerk_ramps():
    """DCT_Status override: from 5 m/s, the acceleration rises 0 -> 2 m/s^2 over 3.0..3.2 s
    (+10 m/s^3) and falls back over 4.0..4.2 s (-10 m/s^3); speeds in the DBC's 0.25 km/h steps."""
    def accel(t):
        return min(max(10.0 * (t - 3.0), 0.0), 2.0) - min(max(10.0 * (t - 4.0), 0.0), 2.0)

    state = {"t": 0.0, "v": 5.0}

    def f(t):
        t0, n = state["t"], 200
        for i in range(n):
            state["v"] += accel(t0 + (t - t0) * (i + 0.5) / n) * (t - t0) / n
        state["t"] = t
        return {"DCT_VehicleSpeed": round(state["v"] * 3.6 / 0.25) * 0.25}

    return f


@pytest.mark.parametrize("window, passed", [
    ("{after: 2.5, before: 3.6, max: 12}", True),  # +10 m/s^3, the filter keeps it within ~10 %
    ("{after: 2.5, before: 3.6, max: 8}", False),
    ("{after: 3.7, before: 4.6, max: 8}", False),  # the -10 m/s^3 ramp counts by magnitude
    ("{after: 5.0, before: 5.9, max: 1}", True),  # steady acceleration: no jerk
])
def test_peak_jerk_in_a_window(db, window, passed):
    frames = synthlog.make_frames(overrides={"DCT_Status": _jerk_ramps()})
    (ok, detail), = outcomes(db, f"  peak_jerk: {window}\n", frames)
    assert ok is passed, detail
    assert detail.startswith("peak ") and detail.endswith(" s")


@pytest.mark.parametrize("window, passed", [
    ("{after: 1.5, before: 2.5, max: 50}", False),  # 60 W on actuator 2 from 2.0 to 2.1 s
    ("{after: 1.5, before: 2.5, max: 61}", True),
    ("{after: 2.2, before: 5.0, max: 2}", True),
])
def test_peak_actuator_power_in_a_window(db, window, passed):
    power = {"ACT_Power": lambda t: {"ACT1_ElecPower": 1.0, "ACT2_ElecPower": 60.0 if 2.0 <= t < 2.1 else 1.0}}
    (ok, detail), = outcomes(db, f"  peak_actuator_power: {window}\n", synthlog.make_frames(overrides=power))
    assert ok is passed, detail
    assert "actuator 1: peak 1.00 W" in detail


@pytest.mark.parametrize("expect, error", [
    ("  peak_jerk: {after: 1, before: 2}\n", "e.yaml:6: expect.peak_jerk: missing field 'max'"),
    ("  peak_actuator_power: {after: 2, before: 1, max: 50}\n", "e.yaml:6: expect.peak_actuator_power.before:"),
    ("  peak_jerk: {after: 1, before: 2, max: 0}\n", "e.yaml:6: expect.peak_jerk.max:"),
])
def test_peak_expectations_refuse_bad_windows(db, expect, error):
    with pytest.raises(scenario.ScenarioError) as exc:
        scenario.loads(BASE + "expect:\n" + expect, "e.yaml", db)
    assert str(exc.value).startswith(error), str(exc.value)
