"""What the real-time tests start ends with the process that started it: a pytest killed
mid-run (SIGKILL, no fixture torn down) must not leave its namespace runner or a
SCHED_FIFO node running beside the next run. Checked with ``sleep`` in the node's place,
its starter killed with SIGKILL.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import netns

#: Starts CMD (argv[2:] as JSON), writes its pid to argv[1], then waits to be killed.
STARTER = r'''
import json, subprocess, sys, time
child = subprocess.Popen(json.loads(sys.argv[2]))
open(sys.argv[1], "w").write(str(child.pid))
time.sleep(120)
'''


def _alive(pid: int) -> bool:
    """Running and not a zombie (a killed orphan stays a zombie until its reaper waits)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


def _comm(pid: int) -> str | None:
    """The command name of `pid` (/proc/PID/comm), None once it is gone."""
    try:
        return Path(f"/proc/{pid}/comm").read_text().strip()
    except FileNotFoundError:
        return None


def _survives_its_starter(cmd: list[str], tmp_path: Path) -> bool:
    pid_file = tmp_path / f"pid{len(list(tmp_path.iterdir()))}"  # one per call
    starter = subprocess.Popen([sys.executable, "-c", STARTER, str(pid_file), json.dumps(cmd)])
    try:
        deadline = time.monotonic() + 10
        while not (pid_file.exists() and pid_file.read_text()):
            assert time.monotonic() < deadline, "the starter never started its child"
            time.sleep(0.05)
        pid = int(pid_file.read_text())
        # Killed before the exec chain (setpriv, unshare, sh, chrt) has reached `sleep`,
        # the starter could die before setpriv set the signal: wait for the end of it.
        while _comm(pid) != "sleep":
            assert time.monotonic() < deadline, f"the child never became sleep: {_comm(pid)!r}"
            time.sleep(0.01)
    finally:
        starter.kill()
        starter.wait()
    # The child's pid is reused only after it is reaped, and an orphan still alive is not.
    deadline = time.monotonic() + 5
    while _alive(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    survived = _alive(pid)
    if survived:
        os.kill(pid, signal.SIGKILL)
    return survived


def test_a_node_dies_with_the_process_that_started_it(tmp_path):
    assert netns.die_with_parent_prefix(), "setpriv (util-linux) is not installed"
    assert not _survives_its_starter([*netns.node_prefix(), "sleep", "60"], tmp_path)
    # the check itself: without the prefix the same child outlives its starter
    assert _survives_its_starter(["sleep", "60"], tmp_path)


def test_a_namespace_runner_dies_with_the_process_that_started_it(tmp_path):
    if not netns.private_netns_possible():
        netns.unavailable("netns test", "no private network namespace can be made here")
    if os.geteuid() != 0:
        pytest.skip("in_private_netns uses unshare --net, which needs root")
    assert not _survives_its_starter(netns.in_private_netns("sleep", "60"), tmp_path)
