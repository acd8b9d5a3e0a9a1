"""A private network namespace with loopback only, for the udp_multicast tests
(test_udp_multicast.py, test_lockstep_udp.py, and the skip rule of test_run_upshift_udp.py,
test_two_hosts_udp.py, test_monitor_tmux.py): multicast follows the routing table,
and here the default route leaves the machine, so no such test runs outside one.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

#: Loopback only, and an IPv4 multicast route to it (IPv6 multicast over lo is not
#: delivered by the kernel, for python-can's bus either). Run as
#: ``unshare --net sh -c NETNS_SETUP sh CMD...``.
NETNS_SETUP = "ip link set lo up && ip route add 224.0.0.0/4 dev lo && exec \"$@\""


def die_with_parent_prefix() -> list[str]:
    """``setpriv --pdeathsig TERM`` (util-linux) where it is installed: the command it
    starts gets SIGTERM when the process that started it dies. A pytest killed mid-run
    (its fixtures never torn down) otherwise left the namespace's runner and its
    SCHED_FIFO ``tcu`` and ``plant`` running, and the next suite's real-time tests
    failed beside them. The signal survives the exec chain up to the node
    (unshare, sh's exec, chrt), none of them set-user-ID. (A child that a Python
    process starts itself gets the same from ``preexec_fn=dct_tools.die_with_parent``.)"""
    return ["setpriv", "--pdeathsig", "TERM"] if shutil.which("setpriv") else []


def in_private_netns(*cmd: str) -> list[str]:
    """CMD run in a fresh network namespace holding loopback and its multicast route;
    it ends with the process that starts it (die_with_parent_prefix)."""
    return [*die_with_parent_prefix(), "unshare", "--net", "sh", "-c", NETNS_SETUP, "sh", *cmd]


#: Where the real-time tests on the host run `tcu` and `plant`: SCHED_FIFO 60, the
#: priority the VM gives them (tests/vcan-common.sh: rt 60), and how an ECU runs its
#: tasks. The Python testers, drivers and recorders stay at normal priority. At normal
#: priority on 2 cores, a Python process starting (dct-diag's imports take about a CPU
#: second) or a busy kernel thread held the plant off for 25-37 ms in about one
#: full-suite run in two: past the TCU's 25 ms plant-loss timeout, so tests that expect no
#: fault saw PlantStatusLost. SCHED_FIFO puts the nodes above that load, not above a
#: stall of the whole machine.
NODE_RT_PRIORITY = 60


def node_prefix() -> list[str]:
    """What goes in front of a node's command line: die_with_parent_prefix, then
    ``chrt -f NODE_RT_PRIORITY`` where this process may set it (root)."""
    cmd = ["chrt", "-f", str(NODE_RT_PRIORITY)]
    if shutil.which("chrt") and subprocess.run([*cmd, "true"], capture_output=True).returncode == 0:
        return [*die_with_parent_prefix(), *cmd]
    return die_with_parent_prefix()


def private_netns_possible() -> bool:
    """A private network namespace can be made here the ways tools/run-upshift tries:
    ``unshare --net`` (root) or ``unshare --user --map-root-user --net``."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return False
    for cmd in (["unshare", "--net", "true"], ["unshare", "--user", "--map-root-user", "--net", "true"]):
        if subprocess.run(cmd, capture_output=True).returncode == 0:
            return True
    return False


def unavailable(what: str, reason: str | None) -> None:
    """Skips the test for ``reason`` (fails it under CI=true, where every test must run);
    nothing when ``reason`` is None."""
    if reason is not None:
        if os.environ.get("CI") == "true":
            pytest.fail(f"{what} cannot run under CI: {reason}")
        pytest.skip(reason)


def require_nodes(bin_dir: Path) -> None:
    """Asserts `tcu` and `plant` are built in ``bin_dir``."""
    missing = [b for b in ("tcu", "plant") if not (bin_dir / b).exists()]
    assert not missing, f"build first (cargo build --release --bins): missing {missing} in {bin_dir}"


def require(what: str, bin_dir: Path) -> None:
    """Skips (fails under CI=true) where no private namespace can be made; asserts the
    nodes are built in ``bin_dir``."""
    reason = None
    if os.geteuid() != 0 or shutil.which("unshare") is None or shutil.which("ip") is None:
        reason = "needs root, unshare and ip for a private network namespace"
    elif subprocess.run(["unshare", "--net", "true"], capture_output=True).returncode != 0:
        reason = "unshare --net failed"
    unavailable(what, reason)
    require_nodes(bin_dir)
