"""End-to-end test on a real vcan0: two processes, python-can, candump, cantools.

`plant` and `tcu` run as two processes on vcan0 (inside a throwaway VM when this
kernel has no CAN: tools/with-vcan0), the python-can driver selects D and holds
25 % throttle, and `candump -L` records the bus. The log, decoded with cantools from
the same DBC, must show every message at its cycle time, the 1 -> 2 upshift through
Fill, Torque, Inertia and End, and commanded and reported clutch forces that agree.
The measurements are kept in out/e2e/ (check.json, check.txt) for the closing notes.
"""
import json
import os
import subprocess
from pathlib import Path

import pytest

import stall_evidence
from dct_tools import candump, load_db, upshift_check

REPO = Path(__file__).resolve().parents[1]
OUT = Path(os.environ.get("DCT_E2E_OUT", REPO / "out" / "e2e"))


# The VM's CPUs are emulated, inside a machine that is itself virtual: now and then
# the whole VM pauses for 30-50 ms, which breaks "no gap over three periods" through
# no fault of the nodes. A failed run is tried again, up to ATTEMPTS runs, only when its
# failures are all gaps in message periods and the stall probe (tests/stall_evidence.py:
# no part of the product) saw, for each gap, a stall that overlapped it and lasted the gap
# less one cycle; every attempt's verdict and evidence are printed, and every retry goes
# into the ledger that tools/test-all prints at its end.
ATTEMPTS = 3
# Each sender's first 2 s are process start-up in the emulated CPU (the Python driver
# imports cantools, the binaries page in over 9p): periods are measured after that.
SKIP_START_S = 2.0


def bus_wide_silence_s(frames) -> float:
    """Longest time with no frame at all on the bus, after the first second (printed
    next to the probe's evidence; a product symptom, so never a reason to retry)."""
    ts = sorted(f.timestamp for f in frames)
    if len(ts) < 2:
        return 0.0
    start = ts[0] + 1.0
    gaps = [b - a for a, b in zip(ts, ts[1:]) if a >= start]
    return max(gaps, default=0.0)


def unexplained_failures(out: dict, probe: stall_evidence.Probe, opt: upshift_check.Options) -> tuple[list, list]:
    """(the failing period gaps as (message, start s, ms, cycle ms), the failures no stall
    explains) of an upshift_check result. Only a run whose failures are all gaps in
    message periods may run again, and only when the probe saw, for each gap, a stall
    that overlapped it and lasted the gap less one cycle (stall_evidence.explains_gap).
    An upshift, clutch or E2E failure, or a median period off its cycle, never is."""
    if out["pass"]:
        return [], []
    bad = [r for r in out["periods"] if not r.passed]
    others = [r for r in [out["upshift"], *out["clutches"], *out["frames"]] if not r.passed]
    medians = [r for r in bad if r.data.get("max_gap_at_s") is None or r.data.get("median_ms") is None
               or abs(r.data["median_ms"] - r.data["cycle_ms"]) > opt.period_tol * r.data["cycle_ms"]]
    if others or medians or not bad:
        return [], [r.name for r in others + medians] or ["a failure outside the checks"]
    gaps = [(r.data["message"], out["t0"] + r.data["max_gap_at_s"], r.data["max_gap_ms"], r.data["cycle_ms"])
            for r in bad]
    return gaps, [g for g in gaps if not stall_evidence.explains_gap(probe, g[1], g[1] + g[2] / 1e3, g[3])]


def run_once(out: Path) -> Path:
    binaries = [REPO / "target" / "release" / b for b in ("tcu", "plant")]
    missing = [str(b) for b in binaries if not b.exists()]
    assert not missing, f"build first (cargo build --release): missing {missing}"
    out.mkdir(parents=True, exist_ok=True)
    log = out / "bus.log"
    # a run that writes nothing must not be judged on an earlier run's files
    for old in (log, out / "e2e.probe"):
        old.unlink(missing_ok=True)
    run = subprocess.run(
        # the VM's own timeout first, so qemu is gone when this one gives up
        [str(REPO / "tools" / "with-vcan0"), "--timeout", "840", "--", str(REPO / "tests" / "e2e_vcan.sh"), str(out)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=900,
    )
    print(run.stdout)
    print(run.stderr)
    assert run.returncode == 0, f"e2e run failed ({run.returncode}): {run.stderr[-2000:]}"
    assert log.exists() and log.stat().st_size > 0, "candump recorded nothing"
    return log


@pytest.fixture(scope="module")
def analysis():
    db = load_db()
    opt = upshift_check.Options(skip_start=SKIP_START_S)
    for attempt in range(1, ATTEMPTS + 1):
        log = run_once(OUT)
        frames, stats = candump.read_log(log)
        # The scenario is the driver's timeline: after its last frame the nodes react
        # to losing it (and are then stopped), which is the fault tests' subject.
        drv_id = db.get_message_by_name("DRV_Inputs").frame_id
        end = max(f.timestamp for f in frames if f.arbitration_id == drv_id)
        frames = [f for f in frames if f.timestamp <= end]
        out = upshift_check.analyse(db, frames, opt)
        text = upshift_check.render(out, opt)
        print(f"--- attempt {attempt} of {ATTEMPTS}\n{text}")
        (OUT / "check.txt").write_text(text + "\n")
        (OUT / "check.json").write_text(json.dumps(upshift_check.to_json(out, str(log), stats, opt), indent=2))
        probe = stall_evidence.read(OUT / "e2e.probe")
        gaps, unexplained = unexplained_failures(out, probe, opt)
        evidence = probe.summary(min(f.timestamp for f in frames) + SKIP_START_S, end)
        if gaps:
            evidence += f"; failing gaps {[(m, round(ms, 1)) for m, _, ms, _ in gaps]}, unexplained by a stall: {len(unexplained)}"
        retry = not out["pass"] and not unexplained and attempt < ATTEMPTS
        print(f"attempt {attempt} of {ATTEMPTS}: {'passed' if out['pass'] else 'FAILED'}; {evidence}; "
              f"longest bus-wide silence {bus_wide_silence_s(frames) * 1e3:.1f} ms (a symptom, not evidence); "
              f"{'running again' if retry else 'final'}")
        if not retry:
            return out
        stall_evidence.record_retry("tests/test_e2e_vcan.py", attempt, evidence)
    raise AssertionError("unreachable")


@pytest.mark.vcan
def test_every_message_at_its_cycle_time(analysis):
    names = {r.data["message"] for r in analysis["periods"]}
    assert names == {m.name for m in load_db().messages if m.cycle_time}
    for r in analysis["periods"]:
        assert r.passed, r.failures
        assert abs(r.data["median_ms"] - r.data["cycle_ms"]) <= 0.05 * r.data["cycle_ms"]
        assert r.data["max_gap_ms"] <= 3 * r.data["cycle_ms"]


@pytest.mark.vcan
def test_gear_goes_one_to_two_through_all_phases(analysis):
    u = analysis["upshift"]
    assert u.passed, u.failures
    assert list(u.data["phase_ms"]) == ["Fill", "Torque", "Inertia", "End"]
    assert all(ms > 0 for ms in u.data["phase_ms"].values())


@pytest.mark.vcan
def test_commanded_and_reported_forces_agree(analysis):
    for r in analysis["clutches"]:
        assert r.passed, r.failures
        assert r.data["lag_ms"] <= 150


@pytest.mark.vcan
def test_e2e_values_on_the_bus_are_correct(analysis):
    for r in analysis["frames"]:
        assert r.passed, r.failures


@pytest.mark.vcan
def test_shift_phases_match_the_closed_loop_run_within_two_cycles(analysis):
    """The same 1 -> 2 upshift without a bus (dct-sim: TCU core and plant core stepped
    together in virtual time, the same driver at 25 %) has the same phase durations as
    the two processes on vcan0, within two CAN cycles (20 ms) each: the TCU's phases; and
    the inertia phase measured from the plant's speeds on the bus within four (40 ms)."""
    sim = REPO / "target" / "release" / "dct-sim"
    assert sim.exists(), "build first (cargo build --release --bins)"
    log = OUT / "closed_loop.log"
    run = subprocess.run([str(sim), "--duration", "9", "--out", str(log)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    db = load_db()
    frames, _ = candump.read_log(log)
    ref = upshift_check.analyse(db, frames, upshift_check.Options(skip_start=0.0))["upshift"]
    assert ref.passed, ref.failures
    bus = analysis["upshift"].data["phase_ms"]
    loop = ref.data["phase_ms"]
    print(f"phase durations [ms]: vcan0 {bus}, closed loop {loop}")
    assert list(bus) == list(loop)
    for phase, ms in loop.items():
        assert abs(bus[phase] - ms) <= 20.0, f"{phase}: {bus[phase]} ms on vcan0, {ms} ms in the closed loop"
    # The TCU's torque phase ends on its 200 ms timer, so the comparison above cannot fail for
    # it: the inertia phase measured from the plant's speeds (slip reversal to synchronisation,
    # upshift_check.inertia_from_slip) must agree too. Each log samples the slip every 10 ms, so
    # each of the four instants is known to one cycle: within 40 ms (vcan0 runs measured 650,
    # 670 and 680 ms against the closed loop's 660; a clutch that drags or lets go early moves
    # it by far more).
    slip_bus, slip_loop = analysis["upshift"].data["inertia_from_slip_ms"], ref.data["inertia_from_slip_ms"]
    print(f"inertia phase from the slip [ms]: vcan0 {slip_bus}, closed loop {slip_loop}")
    assert slip_bus is not None and slip_loop is not None
    assert abs(slip_bus - slip_loop) <= 40.0, f"inertia from the slip: {slip_bus} ms on vcan0, {slip_loop} ms in the closed loop"


@pytest.mark.vcan
def test_autosar_e2e_accepts_every_protected_frame_and_the_tcu_drops_none(analysis):
    """The third-party autosar-e2e package (PyPI) checks the two processes' log: every
    frame of every protected message passes its profile 1 check, and TCU_Diag and
    PLANT_Diag report 0 E2E drops (the INITIAL frame of each sequence is not a drop).
    The driver's DRV_Inputs were protected by autosar-e2e itself (tests/e2e_vcan.sh runs
    dct-drive --e2e autosar-e2e): the 1 -> 2 upshift the other tests check was driven
    through someone else's profile 1 sender."""
    from e2e.p01 import E2E_P01_DATAID_BOTH, e2e_p01_check

    from dct_tools import e2e

    assert "E2E protection: autosar-e2e" in (OUT / "drive.log").read_text(), "the driver did not use autosar-e2e"
    db = load_db()
    frames, _ = candump.read_log(OUT / "bus.log")
    protected = e2e.protected_messages(db)
    # The plant's status frames too, not only the driver's and the TCU's commands.
    assert {m.name for m in protected} >= {"DRV_Inputs", "TCU_ClutchCmd", "TCU_GearCmd", "ACT1_Status", "ACT2_Status",
                                           "ACT_Power", "ENG_Status", "DCT_Status", "DCT_Torque"}
    for msg in protected:
        data = [f.data for f in frames if f.arbitration_id == msg.frame_id]
        passed = sum(e2e_p01_check(bytearray(d), e2e.data_id(msg), data_id_mode=E2E_P01_DATAID_BOTH) for d in data)
        assert len(data) > 100 and passed == len(data), f"{msg.name}: {passed} of {len(data)}"
    for diag, sig in (("TCU_Diag", "TCU_Diag_E2eDropped"), ("PLANT_Diag", "PLANT_Diag_E2eDropped")):
        m = db.get_message_by_name(diag)
        values = [db.decode_message(m.frame_id, f.data)[sig] for f in frames if f.arbitration_id == m.frame_id]
        assert values and max(values) == 0, (diag, max(values, default=None))
