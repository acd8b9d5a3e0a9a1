"""Every scenario of tools/scenarios/ on a real vcan0 (issue 5), in real time and in
lockstep time, with fresh `plant` and `tcu` processes per run.

Real time: tools/scenarios/run-on-vcan.sh (dct-replay on the wall clock, DRV_Inputs timed by
the kernel's broadcast manager). Lockstep:
tests/lockstep_vcan.sh (`plant`/`tcu` --clock lockstep, dct-replay --clock lockstep as
their clock), the real-bus slice below twice on two vCPUs (where vcan gives no order across
senders, nor one sender's when it moves between CPUs: the step's acknowledgements count
its frames, and the nodes pin themselves to one CPU): the two logs must be identical,
byte for byte. Both run inside one VM each (tools/with-vcan0). A real-time scenario that
fails is run again, up to three runs, only when the stall probe (tests/stall_evidence.py,
no part of the product) saw the VM stall while its log was recorded: the emulated VM can
stall all processes at once for tens of ms, which the TCU rightly reports as a lost
message. Every attempt's verdict (exit status and expectations) and evidence are printed;
every retry goes into the ledger tools/test-all prints. Logs and summaries:
out/scenarios/{realtime,lockstep}/.

The lockstep runs over vcan0 are the real-bus slice: two scenario files (the paper's
upshift and selector_at_speed, issue 11's defects) and, in the same VM boot, the first 8 of the 64 random driver
timelines of dct_tools.timeline (seeds 0..7, written to a temporary directory) run twice
each in lockstep, from one Python process (`lockstep_vcan.sh --one-process`: a Python
start costs seconds in the VM); their two logs must be identical too, and the dct-sim log
of the same timeline must be the same frame for frame, but for the lockstep protocol's
own SIM_* frames, which dct-sim's in-process bus does not carry. That is the real-bus
slice: every scenario file and all 64 timelines run the same checks over python-can's
udp_multicast on the host (tests/test_lockstep_udp.py), as separate processes at native
speed, where 128 runs in the VM's emulated CPU cost 11 minutes of CI and the other seven
files another nine. The host's wall time of the VM's runs is
measured from the script's output lines as they arrive.
"""
from __future__ import annotations

import os
import re
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

import stall_evidence
from dct_tools import candump, load_db, replay, scenario, timeline
from lockstep_logs import first_difference, sim_difference

REPO = Path(__file__).resolve().parents[1]
OUT = Path(os.environ.get("DCT_SCENARIOS_OUT", REPO / "out" / "scenarios"))
SCENARIOS = sorted((REPO / "tools" / "scenarios").glob("*.yaml"))
NAMES = [p.stem for p in SCENARIOS]
#: The real-bus slice of the lockstep runs: the paper's upshift, the scenario of issue 11's
#: defects and 8 of the random timelines; tests/test_lockstep_udp.py runs every file and seed.
LOCKSTEP_NAMES = ["paper_upshift", "selector_at_speed"]
LOCKSTEP_SCENARIOS = [p for p in SCENARIOS if p.stem in LOCKSTEP_NAMES]
assert len(LOCKSTEP_SCENARIOS) == len(LOCKSTEP_NAMES), f"missing in tools/scenarios/: {LOCKSTEP_NAMES}"
SEEDS = list(timeline.SEEDS)[:8]
SIM = Path(os.environ.get("DCT_SIM", REPO / "target" / "release" / "dct-sim"))
REPRODUCE = ("reproduce: .venv/bin/python -m dct_tools.timeline --out /tmp/rt {seed} && "
             "tools/with-vcan0 -- tests/lockstep_vcan.sh /tmp/rt/out 2 --one-process /tmp/rt/random_{seed:03d}.yaml && "
             "cmp /tmp/rt/out/random_{seed:03d}.1.log /tmp/rt/out/random_{seed:03d}.2.log")


def vm(script: str, out: Path, *args: str, smp: int = 2, timeout: int = 1200) -> subprocess.CompletedProcess:
    """Runs script OUT ARGS in the VM, killed after ``timeout`` host seconds (its files
    are then lost: the guest syncs only at its end); the result's ``stamped`` holds (host
    monotonic s, stdout line) as each line arrived (with-vcan0 streams the guest's output live)."""
    for b in ("tcu", "plant"):
        assert (REPO / "target" / "release" / b).exists(), "build first (cargo build --release --bins)"
    out.mkdir(parents=True, exist_ok=True)
    cmd = [str(REPO / "tools" / "with-vcan0"), "--smp", str(smp), "--timeout", str(timeout), "--",
           str(REPO / script), str(out), *args]
    with tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=err, text=True)
        watchdog = threading.Timer(timeout + 300, proc.kill)
        watchdog.start()
        stamped = [(time.monotonic(), line.rstrip("\n")) for line in proc.stdout]
        rc = proc.wait()
        watchdog.cancel()
        err.seek(0)
        stderr = err.read()
    run = subprocess.CompletedProcess(cmd, rc, "\n".join(line for _, line in stamped) + "\n", stderr)
    run.stamped = stamped
    print(run.stdout)
    print(run.stderr[-3000:])
    return run


def verdict(out: Path, name: str, rc: int | None) -> tuple[bool, str]:
    """A run passes when run-on-vcan.sh reported its exit status 0 and its summary says
    every expectation passed: both, on every attempt."""
    f = out / f"{name}.out"
    text = f.read_text() if f.exists() else ""
    ok = rc == 0 and "expectations passed" in text and "FAILED" not in text
    return ok, f"exit {rc if rc is not None else 'not reported'}, " + (
        "expectations passed" if "expectations passed" in text and "FAILED" not in text else "expectations FAILED")


def exit_codes(run: subprocess.CompletedProcess) -> dict[str, int]:
    """Each scenario's exit status from run-on-vcan.sh's 'run-on-vcan: NAME (SENDER): exit RC;' lines."""
    codes = {}
    for line in run.stdout.splitlines():
        m = re.match(r"run-on-vcan: (\S+) \(\w+\): exit (\d+);", line)
        if m:
            codes[m.group(1)] = int(m.group(2))
    return codes


def log_span(log: Path) -> tuple[float | None, float | None]:
    """The wall-clock span of a run's log (the scenario from its t = 0), or (None, None)."""
    if not log.exists():
        return None, None
    frames, _ = candump.read_log(log)
    ts = [f.timestamp for f in frames]
    return (min(ts), max(ts)) if ts else (None, None)


@dataclass
class Realtime:
    out: Path
    verdicts: dict[str, tuple[bool, str]]  # scenario -> its last attempt's (passed, what)


@pytest.fixture(scope="module")
def realtime() -> Realtime:
    """Every scenario once; a failed one again, up to three runs, only when its stall probe
    saw the VM stall while its log was recorded (tests/stall_evidence.py)."""
    out = OUT / "realtime"
    for old in [*out.glob("*.out"), *out.glob("*.probe"), *out.glob("*.log")]:
        old.unlink()  # nothing may be judged on an earlier run's files
    todo = list(SCENARIOS)
    retries = 0
    verdicts: dict[str, tuple[bool, str]] = {}
    for attempt in (1, 2, 3):
        run = vm("tools/scenarios/run-on-vcan.sh", out, "auto", *map(str, todo))
        codes = exit_codes(run)
        again = []
        for p in todo:
            ok, what = verdict(out, p.stem, codes.get(p.stem))
            verdicts[p.stem] = (ok, what)
            probe = stall_evidence.read(out / f"{p.stem}.probe")
            t0, t1 = log_span(out / f"{p.stem}.log")
            evidence = probe.summary(t0, t1)
            retry = not ok and attempt < 3 and t0 is not None and stall_evidence.stalled(probe, t0, t1)
            print(f"realtime {p.stem}: attempt {attempt}: {'passed' if ok else 'FAILED'} ({what}); {evidence}; "
                  f"{'running again' if retry else 'final'}")
            if retry:
                again.append(p)
                stall_evidence.record_retry(f"tests/test_scenarios_vcan.py realtime {p.stem}", attempt, evidence)
                for ext in ("out", "probe", "log"):
                    f = out / f"{p.stem}.{ext}"
                    if f.exists():
                        f.replace(out / f"{p.stem}.attempt{attempt}.{ext}")
        if not again:
            break
        retries += len(again)
        todo = again
    print(f"realtime: {len(SCENARIOS)} scenarios, {retries} retried on the probe's evidence")
    return Realtime(out, verdicts)


@dataclass
class Lockstep:
    out: Path
    timelines: dict[int, Path]  # seed -> its scenario file
    random_s: float | None  # host seconds of the random timelines' runs


@pytest.fixture(scope="module")
def lockstep(tmp_path_factory) -> Lockstep:
    out = OUT / "lockstep"
    for old in out.glob("random_*"):
        old.unlink()  # a run that writes nothing must not pass on an earlier run's logs
    # /tmp is the same directory inside the VM
    files = dict(zip(SEEDS, timeline.write(tmp_path_factory.mktemp("timelines"), SEEDS)))
    # Two vCPUs: the protocol must not depend on a global order of frames across
    # senders, which a multi-CPU vcan does not give (issue 11).
    for old in out.glob("*.log"):
        old.unlink()
    # One Python process for all: a dct-replay start costs 35-40 s in the VM, 18 of
    # them were 11 of CI's 45 minutes. The expectations are judged here, from the log.
    run = vm("tests/lockstep_vcan.sh", out, "2", "--one-process", *map(str, LOCKSTEP_SCENARIOS), *map(str, files.values()),
             timeout=3600)
    marks = [t for t, line in run.stamped if line.startswith("lockstep: one process:")]
    return Lockstep(out, files, marks[1] - marks[0] if len(marks) == 2 else None)


@pytest.mark.vcan
@pytest.mark.parametrize("name", NAMES)
def test_scenario_passes_in_real_time(realtime, name):
    f = realtime.out / f"{name}.out"
    ok, what = realtime.verdicts[name]
    assert ok, f"{what}\n{f.read_text() if f.exists() else '(no summary)'}"


@pytest.mark.vcan
@pytest.mark.parametrize("name", LOCKSTEP_NAMES)
def test_scenario_passes_in_lockstep(lockstep, name):
    log = lockstep.out / f"{name}.1.log"
    assert log.exists(), f"{name}: no lockstep log (see the lockstep lines above)"
    db = load_db()
    sc = scenario.load(REPO / "tools" / "scenarios" / f"{name}.yaml", db)
    frames, _ = candump.read_log(log)
    res = replay.lockstep_result(db, sc, frames)
    lines = replay.summary(sc, res, str(log))
    print("\n".join(lines))
    assert res.outcomes, f"{name}: the scenario file has no expectations"
    assert res.passed, "\n".join(lines)


@pytest.mark.vcan
@pytest.mark.parametrize("name", LOCKSTEP_NAMES)
def test_two_lockstep_runs_give_identical_logs(lockstep, name):
    a = (lockstep.out / f"{name}.1.log").read_bytes()
    b = (lockstep.out / f"{name}.2.log").read_bytes()
    assert len(a) > 100_000, "the lockstep log is nearly empty"
    if a != b:
        pytest.fail(f"logs differ {first_difference(a, b)}")


@pytest.mark.vcan
@pytest.mark.parametrize("seed", SEEDS, ids=[f"seed{s}" for s in SEEDS])
def test_a_random_timeline_gives_identical_logs_in_two_lockstep_runs(lockstep, seed):
    logs = [lockstep.out / f"random_{seed:03d}.{k}.log" for k in (1, 2)]
    missing = [p.name for p in logs if not p.exists()]
    assert not missing, f"seed {seed}: no log {missing} (see the lockstep lines above); {REPRODUCE.format(seed=seed)}"
    a, b = (p.read_bytes() for p in logs)
    frames, _ = candump.read_log(logs[0])
    print(f"seed {seed}: {len(frames)} frames; {timeline.drive_summary(load_db(), frames)}")
    assert len(frames) > 4000, f"seed {seed}: only {len(frames)} frames"
    assert a == b, f"seed {seed}: the two lockstep logs differ {first_difference(a, b)}; {REPRODUCE.format(seed=seed)}"


@pytest.mark.vcan
@pytest.mark.parametrize("seed", SEEDS, ids=[f"seed{s}" for s in SEEDS])
def test_the_dct_sim_log_of_a_random_timeline_is_the_lockstep_log(lockstep, tmp_path, seed):
    if not os.access(SIM, os.X_OK):
        pytest.skip(f"{SIM} not built")
    vcan = lockstep.out / f"random_{seed:03d}.1.log"
    assert vcan.exists(), f"seed {seed}: no lockstep log"
    sim = tmp_path / "sim.log"
    run = subprocess.run([str(SIM), "scenario", str(lockstep.timelines[seed]), "--out", str(sim)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    diff, n = sim_difference(vcan.read_text(), sim.read_text())
    assert n > 3000, f"seed {seed}: only {n} frames without SIM_*"
    assert diff is None, (f"seed {seed}: the lockstep log over vcan0 (SIM_* frames left out) and the dct-sim log "
                          f"differ {diff}")


@pytest.mark.vcan
def test_the_random_lockstep_runs_ran_and_their_time_is_reported(lockstep):
    # The time is a figure for the reader, not a bound: wall time on a shared machine is
    # no test.
    assert lockstep.random_s is not None, "the one-process lockstep runs did not start or end"
    print(f"{len(SEEDS)} random timelines x 2 lockstep runs: {lockstep.random_s:.0f} s of host wall time")
