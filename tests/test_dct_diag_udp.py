"""dct-diag against the running `tcu` (and `plant`) on python-can's udp_multicast bus,
in a private network namespace with loopback only: each command's output and exit
status, as a user runs them.

Needs root (``unshare --net``) and target/release/{tcu,plant}; skips without them,
except under CI=true, where it fails.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest
import subprocess

import netns

REPO = Path(__file__).resolve().parents[1]
BIN_DIR = Path(os.environ.get("DCT_UDP_BIN_DIR", REPO / "target" / "release"))
GROUP = "239.74.163.5"
#: (name, dct-diag arguments) run one after the other against one TCU and plant.
COMMANDS = [
    ("read", ["read", "VIN", "EngineSpeed", "ActiveDiagnosticSession"]),
    ("read unknown", ["read", "Nope"]),
    ("read locked", ["read", "KissPointAngle"]),
    # (An --unlock leaves the TCU in the extended session until its S3 timeout.)
    ("routine unknown", ["routine", "Nope"]),
    ("routine in default", ["routine", "LearnKissPoints"]),
    ("read unlocked", ["--unlock", "read", "KissPointAngle", "ActiveDiagnosticSession"]),
    ("routine results first", ["--unlock", "routine", "LearnKissPoints", "results"]),
    ("routine", ["--unlock", "routine", "LearnKissPoints"]),
    ("read kiss", ["read", "Clutch1KissPoint", "Clutch2KissPoint"]),
    ("self-test", ["--unlock", "routine", "ActuatorSelfTest"]),
    ("self-test stop", ["--unlock", "routine", "ActuatorSelfTest", "stop"]),
    ("routine bad action", ["routine", "ActuatorSelfTest", "again"]),
    ("raw", ["raw", "3E00"]),
    ("raw nrc", ["raw", "3E01"]),
    ("raw not hex", ["raw", "zz"]),
    ("dtc", ["--mask", "01", "dtc"]),
    ("kill plant", None),
    ("dtc after loss", ["dtc"]),
    ("clear", ["clear"]),
    ("dtc after clear", ["dtc"]),
    ("reset", ["reset", "hard"]),
    ("reset bad", ["reset", "warm"]),
]

RUNNER = r'''
import json, subprocess, sys, time
bin_dir, group, commands, out, rt = sys.argv[1], sys.argv[2], json.loads(sys.argv[3]), sys.argv[4], json.loads(sys.argv[5])
iface = "udp_multicast:" + group
plant = subprocess.Popen([*rt, bin_dir + "/plant", "--iface", iface], stderr=subprocess.DEVNULL)
tcu = subprocess.Popen([*rt, bin_dir + "/tcu", "--iface", iface], stderr=subprocess.DEVNULL)
# A driver standing in P (LearnKissPoints needs the driver's frames).
driver = subprocess.Popen([sys.executable, "-m", "dct_tools.drive", "--interface", "udp_multicast", "--channel", group,
                           "--selector", "P", "--throttle", "0", "--duration", "600"], stderr=subprocess.DEVNULL)
time.sleep(1.0)
results = {}
for name, argv in commands:
    if argv is None:
        plant.kill(); plant.wait(); time.sleep(0.5)
        continue
    p = subprocess.run([sys.executable, "-m", "dct_tools.diag", "--interface", "udp_multicast",
                        "--channel", group, *argv], capture_output=True, text=True, timeout=30)
    results[name] = {"rc": p.returncode, "out": p.stdout, "err": p.stderr}
for p in (plant, tcu, driver):
    if p.poll() is None:
        p.terminate(); p.wait(5)
open(out, "w").write(json.dumps(results))
'''


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> dict:
    netns.require("dct-diag test", BIN_DIR)
    out = tmp_path_factory.mktemp("diag") / "results.json"
    cmd = netns.in_private_netns(sys.executable, "-c", RUNNER, str(BIN_DIR), GROUP, json.dumps(COMMANDS), str(out),
                                json.dumps(netns.node_prefix()))
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    r = json.loads(out.read_text())
    for name, v in r.items():
        print(f"--- {name}: rc {v['rc']}\n{v['out']}{v['err']}")
    return r


def test_read_prints_each_did_with_its_unit(results):
    r = results["read"]
    assert r["rc"] == 0, r["err"]
    lines = r["out"].splitlines()
    assert lines[0] == "VIN = DCT0EMU0000000001"
    assert lines[1].startswith("EngineSpeed = ") and lines[1].endswith(" rpm")
    assert lines[2] == "ActiveDiagnosticSession = 1"


def test_unknown_names_and_bad_arguments_are_usage_errors(results):
    assert results["read unknown"]["rc"] == 2 and "unknown DID ['Nope']" in results["read unknown"]["err"]
    assert results["raw not hex"]["rc"] == 2 and "not hex" in results["raw not hex"]["err"]
    assert results["reset bad"]["rc"] == 2


def test_a_did_of_the_extended_session_needs_unlock(results):
    locked = results["read locked"]
    assert locked["rc"] == 1 and "NRC 0x31" in locked["err"]
    unlocked = results["read unlocked"]
    assert unlocked["rc"] == 0, unlocked["err"]
    assert unlocked["out"].splitlines()[1] == "ActiveDiagnosticSession = 3"


def test_raw_prints_the_response_and_a_negative_one_exits_1(results):
    assert (results["raw"]["rc"], results["raw"]["out"].strip()) == (0, "7e00")
    assert (results["raw nrc"]["rc"], results["raw nrc"]["out"].strip()) == (1, "7f3e12")


def test_dtc_lists_the_plant_loss_with_its_status_and_clear_removes_it(results):
    # Mask 01: none failing now. (Twice, in full-suite runs on 2 cores, PlantStatusLost
    # had failed and healed by then: a real gap of over 25 ms in the plant's frames as
    # the TCU saw them, while dct-diag's Pythons started; see the stop 25 note.)
    assert results["dtc"]["out"].strip() == "no DTC"
    after = results["dtc after loss"]["out"]
    assert "C10000 PlantStatusLost" in after and "testFailed " in after and "confirmedDTC" in after
    assert results["clear"]["rc"] == 0
    # The plant is still gone: the code stays active (its monitor would fail again at once).
    assert "C10000 PlantStatusLost" in results["dtc after clear"]["out"]
    assert results["reset"]["rc"] == 0


def test_routine_learns_the_kiss_points_and_names_its_results(results):
    assert results["routine unknown"]["rc"] == 2 and "routine LearnKissPoints" in results["routine unknown"]["err"]
    # 0x31 is served in the extended session only; no results before a start.
    assert results["routine in default"]["rc"] == 1 and "NRC 0x7F" in results["routine in default"]["err"]
    first = results["routine results first"]
    assert first["rc"] == 1 and "NRC 0x24" in first["err"], first
    r = results["routine"]
    assert r["rc"] == 0, r["err"]
    lines = r["out"].splitlines()
    assert lines[0] == "LearnKissPoints: completed"
    # The plant's new clutches touch at 8.292 rad (sim/tests/kiss_learn.rs's table).
    learned = []
    for k, line in zip((1, 2), lines[1:]):
        name, value, unit = line.replace(" = ", " ").split()
        assert (name, unit) == (f"Clutch{k}KissPoint", "rad"), line
        assert abs(float(value) - 8.292) < 0.1, line
        learned.append(line)
    # What is in use afterwards, read as DIDs.
    assert results["read kiss"]["out"].splitlines() == learned


def test_the_self_test_prints_each_actuator_s_figures(results):
    r = results["self-test"]
    assert r["rc"] == 0, r["err"]
    lines = r["out"].splitlines()
    assert lines[0] == "ActuatorSelfTest: completed"
    values = {line.split(" = ")[0]: line.split(" = ")[1] for line in lines[1:]}
    assert list(values) == [f"Actuator{k}{what}" for k in (1, 2) for what in ("SelfTest", "TravelTime", "PeakCurrent")]
    for k in (1, 2):
        assert values[f"Actuator{k}SelfTest"] == "0"
        assert values[f"Actuator{k}TravelTime"].endswith(" ms")
        assert 80 <= float(values[f"Actuator{k}TravelTime"].split()[0]) <= 300
        assert values[f"Actuator{k}PeakCurrent"].endswith(" A")
    # Nothing runs any more: a stop is out of sequence; a bad action is a usage error.
    stop = results["self-test stop"]
    assert stop["rc"] == 1 and "NRC 0x24" in stop["err"], stop
    assert results["routine bad action"]["rc"] == 2
