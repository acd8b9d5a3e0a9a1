"""Two hosts over real SocketCAN (issue 16), in the VM: the plant in network namespace
A on one end of a vxcan pair, the TCU, the python-can driver and candump in B on
another's, the pairs' peers joined by the kernel's CAN gateway (tests/two_hosts_vcan.sh).
Judged on host B's recording: the 1 -> 2 upshift passes dct-check-upshift (periods,
phases, forces, E2E), the plant's frames are there (they can only have come through
vxcan and can-gw: each namespace holds loopback and its own vxcan end only), and the
gateway counted the frames both ways.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from dct_tools import candump, load_db

pytestmark = pytest.mark.vcan

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("two_hosts_vcan")
    p = subprocess.run(
        # The VM's own timeout first, so qemu is gone when this one gives up.
        [str(REPO / "tools" / "with-vcan0"), "--module", "vxcan", "--timeout", "540", "--",
         str(REPO / "tests" / "two_hosts_vcan.sh"), str(out)],
        cwd=REPO, capture_output=True, text=True, timeout=600)
    print(p.stdout[-1500:], p.stderr[-1500:])
    assert p.returncode == 0, f"two_hosts_vcan.sh exited {p.returncode}:\n{p.stderr[-3000:]}"
    return out


def test_each_namespace_holds_only_loopback_and_its_vxcan_end(run):
    for host, end in (("a", "vxa0"), ("b", "vxb0")):
        names = {line.split(":")[1].strip().split("@")[0] for line in (run / f"links_{host}.txt").read_text().splitlines()}
        assert names == {"lo", end}, names


def test_the_upshift_passes_across_the_can_gateway(run):
    check = subprocess.run([str(REPO / ".venv" / "bin" / "dct-check-upshift"), str(run / "bus_b.log")],
                           capture_output=True, text=True)
    print(check.stdout[-2500:])
    assert check.returncode == 0, check.stdout[-4000:]
    assert "b. upshift 1->2: pass" in check.stdout


def test_host_b_heard_the_plant_and_the_gateway_carried_both_ways(run):
    db = load_db()
    frames, _ = candump.read_log(run / "bus_b.log")
    plant = {db.get_message_by_name(n).frame_id for n in ("ACT1_Status", "ENG_Status", "DCT_Status")}
    assert sum(f.arbitration_id in plant for f in frames) > 3 * 1000
    handled = {m.group(1): int(m.group(2))
               for m in re.finditer(r"-s (\w+) -d \w+ -e # (\d+) handled", (run / "cangw.txt").read_text())}
    # From A: the plant's ten messages; from B: the TCU's and the driver's.
    assert handled.get("vxa1", 0) > 5000 and handled.get("vxb1", 0) > 3000, handled
