"""The stall probe and the retry rule built on it (issue 14): the vcan0 tests may run a
failed run again only when tools/stall-probe saw the machine stall for STALL_MS or more
within the judged window. Here the probe runs on this machine and is stopped by SIGSTOP
for a known time (a stall it must see), and the rule is checked on written records."""
from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

import stall_evidence as se

REPO = Path(__file__).resolve().parents[1]
PROBE = REPO / "target" / "release" / "stall-probe"


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "run.probe"
    p.write_text(text)
    return p


RECORDS = """start cpus=0,1 period_ms=2 late_ms=5 policy=fifo rt_runtime_us=950000 epoch=1000.000000
alive cpu=0 t=1.000 wakeups=500 max_late_ms=0.4
alive cpu=1 t=1.000 wakeups=500 max_late_ms=0.3
late cpu=1 t=1.500000 late_ms=12.000
late cpu=0 t=1.501000 late_ms=11.000
late cpu=0 t=2.500000 late_ms=35.000
late cpu=1 t=2.498000 late_ms=33.000
late cpu=1 t=2.800000 late_ms=45.000
alive cpu=0 t=3.000 wakeups=1480 max_late_ms=35.0
alive cpu=1 t=3.000 wakeups=1490 max_late_ms=45.0
"""


def test_a_stall_of_at_least_stall_ms_on_every_cpu_is_evidence_and_a_shorter_one_is_not(tmp_path):
    p = se.read(write(tmp_path, RECORDS))
    assert p.error is None and p.cpus == [0, 1] and p.covered_s == 3.0 and p.wakeups == 2970
    assert p.policy == "fifo" and p.rt_runtime_us == "950000"
    # 12 and 11 ms on both CPUs: under STALL_MS = 20 ms; 35 and 33 ms at once: a stall;
    # 45 ms on cpu 1 alone (the other CPU ran): a process's doing, not the machine's
    assert sorted((x.cpu, x.late_ms) for x in p.stalls()) == [(0, 35.0), (1, 33.0)]
    assert se.stalled(p)
    assert "2 stall(s) >= 20 ms on every CPU" in p.summary() and "35 ms on cpu 0 at 2.50 s" in p.summary()


def test_a_stall_of_one_cpu_alone_is_no_evidence(tmp_path):
    p = se.read(write(tmp_path, RECORDS))
    assert not se.stalled(p, 1002.6, 1010.0)  # only cpu 1's 45 ms lies in that window


def test_only_a_stall_inside_the_judged_window_counts(tmp_path):
    p = se.read(write(tmp_path, RECORDS))
    # the 35 ms stall ended at wall clock 1002.5 and began at 1002.465
    assert se.stalled(p, 1002.0, 1002.6)
    assert se.stalled(p, 1002.47, 1002.6)  # the window starts inside the stall
    assert se.stalled(p, 1000.0, 1002.47)  # the window ends inside the stall
    assert not se.stalled(p, 1000.0, 1002.4)


def test_a_gap_is_explained_only_by_a_stall_over_it_as_long_as_the_gap_less_a_cycle(tmp_path):
    p = se.read(write(tmp_path, RECORDS))
    # a 40 ms gap of a 10 ms message around the stall: needs 30 ms, had 35 and 33
    assert se.explains_gap(p, 1002.46, 1002.50, 10.0)
    # a 50 ms gap needs 40 ms: longer than the stall
    assert not se.explains_gap(p, 1002.45, 1002.50, 10.0)
    # the same 40 ms gap a second later: the stall did not overlap it
    assert not se.explains_gap(p, 1003.46, 1003.50, 10.0)


@pytest.mark.parametrize("text, why", [
    (None, "no probe file"),
    ("start cpus=0,1 period_ms=2 late_ms=5 policy=fifo rt_runtime_us=-1 epoch=1.0\n"
     "alive cpu=0 t=1.000 wakeups=500 max_late_ms=1\nlate cpu=0 t=0.5 late_ms=50\n", "1 of 2 CPUs reported alive"),
    (RECORDS.replace("policy=fifo", "policy=other"), "not SCHED_FIFO"),
    ("error no target/release/stall-probe (cargo build --release)\n", "no target/release/stall-probe"),
    (RECORDS.replace("late_ms=35.000", "late_ms=x"), "bad record"),
])
def test_a_missing_short_or_broken_record_is_no_evidence(tmp_path, text, why):
    path = tmp_path / "run.probe" if text is None else write(tmp_path, text)
    p = se.read(path)
    assert p.error and why in p.error
    assert not se.stalled(p)
    assert not se.explains_gap(p, 1002.46, 1002.50, 10.0)
    assert "no evidence" in p.summary()


def test_a_retry_goes_into_the_ledger(tmp_path, monkeypatch):
    ledger = tmp_path / "retries.log"
    monkeypatch.setattr(se, "RETRIES", ledger)
    se.record_retry("tests/x.py", 1, "probe run.probe: 1 stall(s) >= 20 ms")
    se.record_retry("tests/y.py", 2, "probe other.probe: 2 stall(s) >= 20 ms")
    assert ledger.read_text().splitlines() == [
        "tests/x.py: attempt 1 failed and was run again: probe run.probe: 1 stall(s) >= 20 ms",
        "tests/y.py: attempt 2 failed and was run again: probe other.probe: 2 stall(s) >= 20 ms",
    ]


@pytest.fixture
def probe_bin():
    if not os.access(PROBE, os.X_OK):
        pytest.skip(f"{PROBE} not built (cargo build --release)")
    return PROBE


def test_the_probe_sees_a_stall_it_did_not_cause(probe_bin, tmp_path):
    """SIGSTOP holds every probe thread for 300 ms, as a stalled VM would: each CPU's
    thread must record a wake-up at least 250 ms late, and SIGTERM must leave the records.
    Run SCHED_FIFO where allowed (root), as the vcan0 scripts run it; else the same
    records are read but are no evidence."""
    out = tmp_path / "p.probe"
    fifo = subprocess.run(["chrt", "-f", "90", "true"], capture_output=True).returncode == 0
    proc = subprocess.Popen([*(["chrt", "-f", "90"] if fifo else []), str(probe_bin), "--out", str(out)])
    try:
        time.sleep(1.3)
        proc.send_signal(signal.SIGSTOP)
        time.sleep(0.3)
        proc.send_signal(signal.SIGCONT)
        time.sleep(1.2)
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    p = se.read(out)
    assert p.cpus == sorted(os.sched_getaffinity(0))
    assert p.covered_s >= 2.0
    long_ = [x for x in p.late if x.late_ms >= 250.0]
    assert sorted({x.cpu for x in long_}) == p.cpus, p.late
    # the stall is placed on the wall clock: it ended between SIGCONT and now
    assert p.epoch + max(x.t for x in long_) <= time.time()
    if fifo:
        assert p.policy == "fifo" and p.error is None, p.error
        assert se.stalled(p)
    else:
        assert p.policy == "other" and "not SCHED_FIFO" in p.error
        assert not se.stalled(p)


def test_the_probe_refuses_a_bad_command_line(probe_bin):
    for args in (["--period-ms", "0", "--out", "/tmp/x"], ["--bogus"], []):
        run = subprocess.run([str(probe_bin), *args], capture_output=True, text=True, timeout=10)
        assert run.returncode == 2 and "stall-probe:" in run.stderr and "Usage" in run.stderr, (args, run.stderr)


def test_the_e2e_test_retries_only_gaps_that_a_stall_explains(tmp_path):
    """tests/test_e2e_vcan.py's rule on an upshift_check result: a failing 10 ms period
    whose 40 ms gap the stall of RECORDS overlapped is explained; the same gap elsewhere,
    a median off its cycle, or any failure that is not a period's, is not."""
    import test_e2e_vcan as e2e_test
    from dct_tools import upshift_check as uc

    probe = se.read(write(tmp_path, RECORDS))
    opt = uc.Options()

    def result(gap_at: float, median_ms: float = 10.0, upshift_ok: bool = True) -> dict:
        period = uc.Result("periods TCU_ClutchCmd", passed=False, failures=["gap"],
                           data={"message": "TCU_ClutchCmd", "cycle_ms": 10, "median_ms": median_ms,
                                 "max_gap_ms": 40.0, "max_gap_at_s": gap_at})
        upshift = uc.Result("upshift", passed=upshift_ok)
        return {"pass": False, "t0": 1000.0, "periods": [period], "upshift": upshift,
                "clutches": [uc.Result("c1"), uc.Result("c2")], "frames": [uc.Result("frames")]}

    gaps, unexplained = e2e_test.unexplained_failures(result(2.46), probe, opt)
    assert len(gaps) == 1 and unexplained == []
    assert e2e_test.unexplained_failures(result(3.46), probe, opt)[1]  # no stall over it
    assert e2e_test.unexplained_failures(result(2.46, median_ms=11.0), probe, opt)[1]  # median off
    assert e2e_test.unexplained_failures(result(2.46, upshift_ok=False), probe, opt)[1]  # not a period
