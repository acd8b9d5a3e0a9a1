"""The TCU's non-volatile memory (`tcu --nvm FILE`) as a user meets it, with dct-diag
(udsoncan + can-isotp) over python-can's udp_multicast bus in a private network
namespace with loopback only: a VIN and a kiss point written by UDS 0x2E, the kiss
points learned by 0x31 LearnKissPoints, and a stored DTC survive a kill -9 (a new operation cycle: no longer failed, still pending and confirmed); a
corrupt file gives defaults, a warning and a confirmed DTC NvmCorrupt (failed until the
defaults are written, at once), and a clear ends it.

Needs root (``unshare --net``) and target/release/{tcu,plant}; skips without them,
except under CI=true, where it fails.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import netns

REPO = Path(__file__).resolve().parents[1]
BIN_DIR = Path(os.environ.get("DCT_UDP_BIN_DIR", REPO / "target" / "release"))
GROUP = "239.74.163.6"
NEW_VIN = "WDB2030461A123456"
#: Steps: ("diag", name, dct-diag args), ("tcu" | "plant" | "driver", "start" | "kill9"),
#: ("corrupt",): garbage into the file. The driver stands in P.
STEPS = [
    ["tcu", "start"], ["plant", "start"],
    ["diag", "vin before", ["read", "VIN"]],
    ["diag", "write locked", ["raw", "2EF190" + NEW_VIN.encode().hex()]],
    ["diag", "write", ["--unlock", "raw", "2EF190" + NEW_VIN.encode().hex()]],
    ["diag", "write bad vin", ["--unlock", "raw", "2EF190" + b"WDB2030461A12345O".hex()]],
    # The kiss point, a calibration value: 7.50 rad (raw 750 at 0.01 rad), and 11.01.
    ["diag", "write kiss", ["--unlock", "raw", "2E013002EE"]],
    ["diag", "write kiss out of range", ["--unlock", "raw", "2E0130044D"]],
    # The upshifts' torque phase time: 300 ms (raw 012C).
    ["diag", "write torque phase", ["--unlock", "raw", "2E0133012C"]],
    # Learned (the plant's linings worn 0.04 mm: its plates touch at 9.305 rad).
    ["driver", "start"],
    ["diag", "learn", ["--unlock", "routine", "LearnKissPoints"]],
    ["driver", "kill9"],
    ["plant", "kill9"],
    ["diag", "dtc before kill", ["dtc"]],
    ["tcu", "kill9"], ["tcu", "start"],
    ["diag", "vin after kill", ["read", "VIN"]],
    ["diag", "kiss after kill", ["--unlock", "read", "KissPointAngle"]],
    ["diag", "learned after kill", ["read", "Clutch1KissPoint", "Clutch2KissPoint"]],
    ["diag", "phases after kill", ["--unlock", "read", "TorquePhaseTime", "InertiaPhaseTime"]],
    ["diag", "dtc after kill", ["dtc"]],
    ["tcu", "kill9"], ["corrupt"], ["tcu", "start"],
    ["diag", "dtc corrupt", ["dtc"]],
    ["diag", "vin corrupt", ["read", "VIN"]],
    ["diag", "clear", ["clear"]],
    ["diag", "dtc cleared", ["dtc"]],
    ["tcu", "kill9"],
]

RUNNER = r'''
import json, os, subprocess, sys, time
bin_dir, group, steps, nvm, out = sys.argv[1], sys.argv[2], json.loads(sys.argv[3]), sys.argv[4], sys.argv[5]
rt = json.loads(sys.argv[6])
iface = "udp_multicast:" + group
procs, results, logs = {}, {}, {}
for step in steps:
    if step[0] in ("tcu", "plant", "driver"):
        who, what = step
        if what == "start":
            cmd = [*rt, bin_dir + "/" + who, "--iface", iface] + {
                "tcu": ["--nvm", nvm], "plant": ["--clutch-wear", "0.04"], "driver": []}[who]
            if who == "driver":
                cmd = [sys.executable, "-m", "dct_tools.drive", "--interface", "udp_multicast", "--channel", group,
                       "--selector", "P", "--throttle", "0", "--duration", "600"]
            procs[who] = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
            time.sleep(1.0)
        else:
            procs[who].kill()
            logs.setdefault(who, []).append(procs[who].communicate()[1])
            time.sleep(0.5)
    elif step[0] == "corrupt":
        open(nvm, "wb").write(b"\x00 not json")
    else:
        _, name, argv = step
        p = subprocess.run([sys.executable, "-m", "dct_tools.diag", "--interface", "udp_multicast",
                            "--channel", group, *argv], capture_output=True, text=True, timeout=30)
        results[name] = {"rc": p.returncode, "out": p.stdout, "err": p.stderr}
        if name == "write":
            results[name]["file"] = open(nvm).read()
for p in procs.values():
    if p.poll() is None:
        p.kill()
open(out, "w").write(json.dumps({"results": results, "logs": logs}))
'''


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> dict:
    netns.require("NVM test", BIN_DIR)
    d = tmp_path_factory.mktemp("nvm")
    cmd = netns.in_private_netns(sys.executable, "-c", RUNNER, str(BIN_DIR), GROUP, json.dumps(STEPS),
                                 str(d / "nvm.json"), str(d / "out.json"), json.dumps(netns.node_prefix()))
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    r = json.loads((d / "out.json").read_text())
    for name, v in r["results"].items():
        print(f"--- {name}: rc {v['rc']}\n{v['out']}{v['err']}")
    return r


def test_a_vin_written_by_0x2e_is_in_the_file_when_the_answer_comes_and_survives_kill_9(run):
    r = run["results"]
    assert r["vin before"]["out"].strip() == "VIN = DCT0EMU0000000001"
    assert (r["write locked"]["rc"], r["write locked"]["out"].strip()) == (1, "7f2e7f"), "extended session only"
    assert (r["write"]["rc"], r["write"]["out"].strip()) == (0, "6ef190")
    assert json.loads(r["write"]["file"])["vin"] == NEW_VIN
    assert (r["write bad vin"]["rc"], r["write bad vin"]["out"].strip()) == (1, "7f2e31"), "not a VIN: O"
    assert r["vin after kill"]["out"].strip() == f"VIN = {NEW_VIN}"


def test_a_kiss_point_written_by_0x2e_survives_kill_9(run):
    r = run["results"]
    assert (r["write kiss"]["rc"], r["write kiss"]["out"].strip()) == (0, "6e0130")
    assert (r["write kiss out of range"]["rc"], r["write kiss out of range"]["out"].strip()) == (1, "7f2e31")
    assert r["kiss after kill"]["out"].strip() == "KissPointAngle = 7.5 rad"
    # Another calibration value, and one never written (the calibration's 700 ms).
    assert (r["write torque phase"]["rc"], r["write torque phase"]["out"].strip()) == (0, "6e0133")
    assert r["phases after kill"]["out"].splitlines() == ["TorquePhaseTime = 300 ms", "InertiaPhaseTime = 700 ms"]


def test_learned_kiss_points_survive_kill_9(run):
    r = run["results"]
    learn = r["learn"]
    assert learn["rc"] == 0, learn["err"]
    lines = learn["out"].splitlines()
    assert lines[0] == "LearnKissPoints: completed"
    # Both within 0.1 rad of where the worn plates touch (9.305 rad, the plant's
    # start-up line and sim/tests/kiss_learn.rs's table), though the written 7.50 rad
    # was in use when the run began.
    for line in lines[1:]:
        assert abs(float(line.split()[2]) - 9.305) < 0.1, line
    assert r["learned after kill"]["out"].splitlines() == lines[1:]


def test_a_stored_dtc_survives_kill_9_confirmed_but_not_failed_this_cycle(run):
    r = run["results"]
    # Failed now, this cycle, pending, confirmed, since the clear; the warning lamp on.
    assert "C10000 PlantStatusLost    status 0xAF" in r["dtc before kill"]["out"]
    # Restored in a new operation cycle whose test has not run (the plant is gone):
    # pending and confirmed, failed since the last clear.
    assert ("C10000 PlantStatusLost    status 0x6C pendingDTC confirmedDTC testFailedSinceLastClear "
            "testNotCompletedThisOperationCycle") in r["dtc after kill"]["out"]


def test_a_corrupt_file_gives_defaults_a_warning_and_a_confirmed_dtc_until_a_clear(run):
    r = run["results"]
    # Failed at the read, passed at the write of the defaults that followed.
    assert (f"060300 {'NvmCorrupt':18} status 0x2E testFailedThisOperationCycle pendingDTC confirmedDTC "
            "testFailedSinceLastClear") in r["dtc corrupt"]["out"]
    assert "C10000" not in r["dtc corrupt"]["out"], "defaults: the old memory is gone"
    assert r["vin corrupt"]["out"].strip() == "VIN = DCT0EMU0000000001"
    assert any("unreadable" in log and "starting from defaults" in log for log in run["logs"]["tcu"])
    assert r["clear"]["rc"] == 0
    assert r["dtc cleared"]["out"].strip() == "no DTC"
