"""The TCU's speed checks (tcu/src/speed_check.rs, stated in dbc/dct.dbc's comments on
ENG_Status and DCT_Status) never refuse the plant's own frames: over every scenario file and
full launches at 10 to 100 % pedal, with both plants, the largest deviations stay under the
DBC's tolerances, and they are the figures the README gives.

- an engaged shaft against the output's speed times its gear's overall ratio (vehicle/dct250.toml);
- the vehicle speed against the output's over the tyre;
- the engine's change between frames (the simple plant's start from 0 to idle in one step is
  the one jump beyond, and it is confirmed by the next frame);
- the engine's torque change between frames, whatever the time between them;
- the actuators' motor angle wherever they report a clamp force (the plates touch).

Needs target/release/dct-sim, or $DCT_SIM."""
from __future__ import annotations

import math
import os
import re
import subprocess
import tomllib
from pathlib import Path

import pytest

from dct_tools import candump, load_db

REPO = Path(__file__).resolve().parents[1]
SIM = Path(os.environ.get("DCT_SIM", REPO / "target" / "release" / "dct-sim"))
SCENARIOS = sorted((REPO / "tools" / "scenarios").glob("*.yaml"))
DB = load_db()
ENG = DB.get_message_by_name("ENG_Status")
DCT = DB.get_message_by_name("DCT_Status")
# ACT1_Status, ACT2_Status by frame ID: the signals' prefix.
ACT = {DB.get_message_by_name(f"ACT{k}_Status").frame_id: f"ACT{k}_" for k in (1, 2)}
# The tyre's rolling radius the TCU's calibration uses [m] (tcu/src/strategy/calibration.rs).
TYRE_M = 0.312


def overall_ratios() -> list[float]:
    g = tomllib.loads((REPO / "vehicle" / "dct250.toml").read_text())["gearbox"]
    return [r * g["final_drives"][k] for r, k in zip(g["ratios"], g["gear_final_drive"])]


def tolerances() -> dict[str, float]:
    eng = DB.get_message_by_name("ENG_Status").comment
    dct = DB.get_message_by_name("DCT_Status").comment
    shaft = re.search(r"more than (\d+) rpm \+ (\d+) %", dct)
    kmh = re.search(r"more than (\d+) km/h", dct)
    rate = re.search(r"than (\d+) rpm/s", eng)
    torque = re.search(r"ENG_Torque more than (\d+) Nm", eng)
    force = re.search(r"NormalForce above (\d+) N while \w+ is below (\d+) rad",
                      DB.get_message_by_name("ACT1_Status").comment)
    assert shaft and kmh and rate and torque and force, "the DBC's comments state the speed checks"
    return {"shaft_rpm": float(shaft[1]), "shaft_share": float(shaft[2]) / 100, "vehicle_kmh": float(kmh[1]),
            "engine_rpm_per_s": float(rate[1]), "engine_torque_nm": float(torque[1]),
            "force_min_n": float(force[1]), "lowest_kiss_rad": float(force[2])}


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> dict[tuple[str, str], list]:
    if not SIM.exists():
        pytest.skip(f"{SIM} missing: cargo build --release --bins")
    out = tmp_path_factory.mktemp("speeds")
    runs = {}
    for model in ("paper", "simple"):
        cmds = {p.stem: ["scenario", str(p)] for p in SCENARIOS}
        for pedal in (10, 30, 60, 100):
            cmds[f"launch{pedal}"] = ["--throttle", str(pedal), "--duration", "20"]
        for name, args in cmds.items():
            log = out / f"{model}-{name}.log"
            subprocess.run([str(SIM), "--model", model, *args, "--out", str(log)], check=True, capture_output=True,
                           timeout=120)
            runs[(model, name)] = [f for f in candump.iter_log(log)
                                   if f.arbitration_id in (ENG.frame_id, DCT.frame_id, *ACT)]
    return runs


def deviations(frames: list) -> dict:
    ratios = overall_ratios()
    worst = {"shaft_rpm": 0.0, "shaft_excess": -math.inf, "vehicle_kmh": 0.0, "engine_jumps": [], "torque_jump": 0.0,
             "clamping_angle": math.inf, "current_a": [math.inf, -math.inf], "speed_rad_s": [math.inf, -math.inf]}
    tol = tolerances()
    prev = None
    for f in frames:
        s = DB.decode_message(f.arbitration_id, f.data, decode_choices=False)
        if f.arbitration_id in ACT:
            p = ACT[f.arbitration_id]
            for key, sig in (("current_a", "MotorCurrent"), ("speed_rad_s", "MotorSpeed")):
                worst[key] = [min(worst[key][0], s[p + sig]), max(worst[key][1], s[p + sig])]
            if s[p + "NormalForce"] > tol["force_min_n"]:
                worst["clamping_angle"] = min(worst["clamping_angle"], s[p + "MotorAngle"])
            continue
        if f.arbitration_id == ENG.frame_id:
            if prev is not None:
                worst["engine_jumps"].append((f.timestamp, abs(s["ENG_Speed"] - prev[1]), f.timestamp - prev[0]))
                worst["torque_jump"] = max(worst["torque_jump"], abs(s["ENG_Torque"] - prev[2]))
            prev = (f.timestamp, s["ENG_Speed"], s["ENG_Torque"])
            continue
        out = s["DCT_OutputSpeed"]
        for gear, speed in (("DCT_OddGearEngaged", "DCT_InputSpeed1"), ("DCT_EvenGearEngaged", "DCT_InputSpeed2")):
            g = int(s[gear])
            if 1 <= g <= len(ratios):
                want = ratios[g - 1] * out
                d = abs(s[speed] - want)
                worst["shaft_rpm"] = max(worst["shaft_rpm"], d)
                worst["shaft_excess"] = max(worst["shaft_excess"], d - tol["shaft_rpm"] - tol["shaft_share"] * want)
        kmh = out * 2 * math.pi / 60 * TYRE_M * 3.6
        worst["vehicle_kmh"] = max(worst["vehicle_kmh"], abs(s["DCT_VehicleSpeed"] - kmh))
    return worst


def test_the_plants_own_speeds_pass_the_checks_and_match_the_readme(logs):
    tol = tolerances()
    per = {k: deviations(v) for k, v in logs.items()}
    shaft = max(d["shaft_rpm"] for d in per.values())
    vehicle = max(d["vehicle_kmh"] for d in per.values())
    paper_jump = max(j for (m, _), d in per.items() if m == "paper" for _, j, _ in d["engine_jumps"])
    assert all(d["shaft_excess"] < 0 for d in per.values()), "an engaged shaft beyond the tolerance"
    assert vehicle < tol["vehicle_kmh"]
    torque = max(d["torque_jump"] for d in per.values())
    paper_torque = max(d["torque_jump"] for (m, _), d in per.items() if m == "paper")
    assert torque < tol["engine_torque_nm"], "a genuine torque change the TCU would hold"
    # The smallest motor angle with a clamp force above the check's.
    clamping = {m: min(d["clamping_angle"] for (mm, _), d in per.items() if mm == m) for m in ("paper", "simple")}
    assert min(clamping.values()) >= tol["lowest_kiss_rad"], clamping
    # Beyond the engine's reach over the time since the frame before: only the simple
    # plant's first frames (0 to idle in one step), which the next frame confirms.
    beyond = [(k, round(t, 3), j) for k, d in per.items() for t, j, dt in d["engine_jumps"]
              if j > tol["engine_rpm_per_s"] * max(dt, 0.01)]
    assert all(k[0] == "simple" and t <= 0.011 for k, t, _ in beyond), beyond
    readme = (REPO / "README.md").read_text()
    said = re.search(rf"overall ratio \({tol['shaft_rpm']:.0f} rpm\s+\+ {100 * tol['shaft_share']:.0f} %; ([\d.]+) rpm "
                     r"at most", readme)
    said_v = re.search(rf"over the tyre \({tol['vehicle_kmh']:.0f} km/h; ([\d.]+) at most\)", readme)
    said_e = re.search(r"\((\d+) rpm between frames at most in the paper plant", readme)
    said_t = re.search(r"torque by (\d+) Nm at most between frames \(the paper plant's (\d+)\)", readme)
    said_f = re.search(r"above 200 N comes at ([\d.]+) rad at the earliest in the paper plant, ([\d.]+) in the\s+simple "
                       r"one", readme)
    assert said and said_v and said_e and said_t and said_f, "the README states the margins"
    # The limits themselves, as the DBC's comments (which the TCU's constants follow) state them.
    said_rate = re.search(r"changes speed by no more\s+than ([\d ]+) rpm/s", readme)
    said_reach = re.search(r"may change by no more than (\d+) Nm from", readme)
    said_bound = re.search(r"more\s+than (\d+) N while the motor is short of (\d+) rad", readme)
    assert said_rate and said_reach and said_bound, "the README states the checks' limits"
    assert float(said_rate[1].replace(" ", "")) == tol["engine_rpm_per_s"]
    assert float(said_reach[1]) == tol["engine_torque_nm"]
    assert (float(said_bound[1]), float(said_bound[2])) == (tol["force_min_n"], tol["lowest_kiss_rad"])
    print(f"largest: engaged shaft {shaft:.2f} rpm off, vehicle {vehicle:.2f} km/h off, paper engine "
          f"{paper_jump:.1f} rpm between frames, torque {torque:.1f} Nm (paper {paper_torque:.1f}), clamp force "
          f"from {clamping} rad on; beyond the "
          f"engine's reach: {beyond}")
    assert float(said[1]) == pytest.approx(shaft, abs=0.05)
    assert float(said_v[1]) == pytest.approx(vehicle, abs=0.05)
    assert float(said_e[1]) == pytest.approx(paper_jump, abs=0.5)
    assert float(said_t[1]) == pytest.approx(torque, abs=0.5)
    assert float(said_t[2]) == pytest.approx(paper_torque, abs=0.5)
    assert float(said_f[1]) == pytest.approx(clamping["paper"], abs=0.005)
    assert float(said_f[2]) == pytest.approx(clamping["simple"], abs=0.005)
    # The simple plant's engine start, the one jump beyond the engine's reach.
    said_start = re.search(r"engine starts from 0 to (\d+) rpm in one", readme)
    assert said_start and beyond, "the README gives the simple plant's engine start"
    assert float(said_start[1]) == pytest.approx(max(j for _, _, j in beyond), abs=0.5)


def test_the_actuator_signals_layout_holds_what_the_paper_models_reach(logs):
    """The README's reasons for ACT1/ACT2_Status' narrowed current and speed signals: what the
    paper models reach, within the signals' ranges."""
    per = [deviations(v) for (m, _), v in logs.items() if m == "paper"]
    current = [min(d["current_a"][0] for d in per), max(d["current_a"][1] for d in per)]
    speed = [min(d["speed_rad_s"][0] for d in per), max(d["speed_rad_s"][1] for d in per)]
    print(f"paper models: motor current {current[0]:.2f}..{current[1]:.2f} A, speed {speed[0]:.2f}..{speed[1]:.2f} rad/s")
    for name, (lo, hi) in (("MotorCurrent", current), ("MotorSpeed", speed)):
        sig = DB.get_message_by_name("ACT1_Status").get_signal_by_name(f"ACT1_{name}")
        assert sig.minimum < lo and hi < sig.maximum, f"{name} {lo}..{hi} beyond {sig.minimum}..{sig.maximum}"
    readme = (REPO / "README.md").read_text()
    said_i = re.search(r"the paper models reach (-?[\d.]+)\.\.(-?[\d.]+) A", readme)
    said_w = re.search(r"reached\s+(-?\d+)\.\.(-?\d+) rad/s", readme)
    assert said_i and said_w, "the README states what the paper models reach"
    assert [float(said_i[1]), float(said_i[2])] == pytest.approx(current, abs=0.01)
    assert [float(said_w[1]), float(said_w[2])] == pytest.approx(speed, abs=0.51)
