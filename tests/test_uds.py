"""The TCU's UDS server against third-party testers: udsoncan's Client over can-isotp
(PyPI, unmodified), the `tcu` and `plant` binaries running, the car driving off in D
meanwhile. One session (tests/uds_probe.py) per bus:

- ``udp``: python-can's udp_multicast bus inside a private network namespace with
  loopback only, the tester on can-isotp's own ISO-TP (CanStack);
- ``vcan`` (marker vcan, in tools/test-all's VM step): vcan0 in the project's VM
  (tools/with-vcan0), the tester on the Linux kernel's ISO-TP (module can-isotp)
  through can-isotp's socket, and the TCU on the kernel's ISO-TP too (`tcu --isotp
  auto`, its default there); on udp_multicast and in lockstep it runs its own
  sans-IO ISO-TP on raw frames;
- ``lockstep``: no bus, `dct-sim serve` in lockstep virtual time, the tester on
  can-isotp's ISO-TP logic stepped with it (dct_tools.simlink).

Each test asserts one service's answers on each bus: a positive response and at least
two NRCs, byte for byte where the standard fixes the bytes. The expected values come
from uds/diagnostics.toml (read with tomllib, as the tester does).

The udp session needs root (``unshare --net``) and target/release/{tcu,plant}; it
skips without them, except under CI=true, where it fails.
"""

from __future__ import annotations

import json
import re
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from dct_tools import load_db
import netns

REPO = Path(__file__).resolve().parents[1]
BIN_DIR = Path(os.environ.get("DCT_UDP_BIN_DIR", REPO / "target" / "release"))
PROBE = Path(__file__).with_name("uds_probe.py")
DESC = tomllib.loads((REPO / "uds" / "diagnostics.toml").read_text())
PLANT_LOST = 0xC10000
#: ISO 14229-1 DTC status bits.
TEST_FAILED, CONFIRMED = 0x01, 0x08


def _session(out: Path, bus: str) -> list[str]:
    # The nodes at the priority of the other real-time tests (netns.NODE_RT_PRIORITY).
    probe = [sys.executable, str(PROBE), "--bin-dir", str(BIN_DIR), "--out", str(out),
             "--rt-priority", str(netns.NODE_RT_PRIORITY)]
    if bus == "lockstep":
        return [*probe, "--bus", "dct-sim"]
    if bus == "udp":
        netns.require("UDS test", BIN_DIR)
        return netns.in_private_netns(*probe, "--bus", "udp_multicast:239.74.163.4")
    # The VM's own timeout first, so qemu is gone when this one gives up.
    return [str(REPO / "tools" / "with-vcan0"), "--timeout", "420", "--",
            *probe, "--bus", "socketcan:vcan0", "--kernel-isotp"]


_RUNS: dict[str, dict] = {}


def _run(bus: str, tmp_path_factory) -> dict:
    """The session on `bus`, once per module (the lockstep one is also compared)."""
    if bus not in _RUNS:
        out = tmp_path_factory.mktemp(f"uds_{bus}") / "run.json"
        p = subprocess.run(_session(out, bus), cwd=REPO, capture_output=True, text=True, timeout=480)
        assert p.returncode == 0, f"probe failed ({p.returncode}): {p.stderr[-3000:]}"
        r = json.loads(out.read_text())
        r["_out"] = str(out)
        print(f"{bus}: udsoncan {r['udsoncan']}")
        for step in r["raw"]:
            print(f"{step['name']:28} {step['req']:>14} -> {step['resp']}")
        _RUNS[bus] = r
    return _RUNS[bus]


@pytest.fixture(scope="module", params=["lockstep", "udp", pytest.param("vcan", marks=pytest.mark.vcan)])
def run(request, tmp_path_factory) -> dict:
    r = _run(request.param, tmp_path_factory)
    r["_bus"] = request.param
    return r


def _answer_kind(resp: str | None) -> str | None:
    """What an answer says, without its live data: an NRC whole, a positive answer by
    its SID and first byte (a sub-function or a DID's high byte), silence as None. The
    OBD DTC lists (43, 47, 4A) by their SID: their first byte counts the DTCs, and on a
    bus a stalled driver script can add a driver-input loss to the plant's (the VM)."""
    if resp is None or resp.startswith("7f"):
        return resp
    if resp[:2] in ("43", "47", "4a"):
        return resp[:2]
    return resp[:4]


def _outcomes(run) -> dict:
    """udsoncan's verdicts in a session (the values read are live)."""
    keys = ["session_extended", "unlock_standing", "io_control_standing", "io_return", "unlock",
            "io_control_in_d", "clear_other_memory", "clear", "dtc_count_after_clear", "routine_in_d"]
    got = {k: run[k] for k in keys}
    got["routine_start"] = (run["routine_start"]["positive"], run["routine_start"]["record"][:2])
    got["self_test"] = (run["self_test"]["positive"], run["self_test"]["record"][:2])
    got["plant_lost"] = [dict(run[k]).get(PLANT_LOST) for k in ("dtcs_plant_lost", "dtcs_plant_back", "dtcs_after_reset")]
    return got


def test_the_lockstep_session_is_reproducible_and_gives_the_answers_of_the_bus(run, tmp_path_factory):
    """udsoncan's session against `dct-sim serve` in lockstep virtual time: two runs
    give the same candump log byte for byte and the same answers, seeds included; on
    a bus (udp_multicast, vcan0) the same session gets the same answers: every raw
    request the same NRC, positive answer or silence, every udsoncan call the same
    verdict."""
    if run["_bus"] == "lockstep":
        again = subprocess.run(_session(Path(run["_out"]).with_name("again.json"), "lockstep"), cwd=REPO,
                               capture_output=True, text=True, timeout=480)
        assert again.returncode == 0, again.stderr[-3000:]
        first, second = Path(run["_out"]), Path(run["_out"]).with_name("again.json")
        assert first.with_suffix(".candump.log").read_bytes() == second.with_suffix(".candump.log").read_bytes()
        other = json.loads(second.read_text())
        assert [s["resp"] for s in run["raw"]] == [s["resp"] for s in other["raw"]]
        assert run["rc"] == {"dct-sim": 0}
        return
    ls = _run("lockstep", tmp_path_factory)
    bus_answers = {s["name"]: _answer_kind(s["resp"]) for s in run["raw"]}
    ls_answers = {s["name"]: _answer_kind(s["resp"]) for s in ls["raw"]}
    assert sorted(bus_answers) == sorted(ls_answers)
    differ = {n: (bus_answers[n], ls_answers[n]) for n in bus_answers if bus_answers[n] != ls_answers[n]}
    assert not differ, f"{run['_bus']} vs lockstep: {differ}"
    assert _outcomes(run) == _outcomes(ls)


def answers(run) -> dict[str, str | None]:
    return {s["name"]: s["resp"] for s in run["raw"]}


def test_the_tcu_serves_on_the_kernel_isotp_on_socketcan_and_its_own_elsewhere(run):
    db = load_db()
    req, resp = (db.get_message_by_name(n).frame_id for n in ("DIAG_TcuPhysReq", "DIAG_TcuPhysResp"))
    kernel = f"diagnostics on the kernel's ISO-TP (can-isotp) on vcan0: 0x{req:03X} -> 0x{resp:03X}"
    if run["_bus"] == "vcan":
        assert kernel in run["tcu_log_head"], run["tcu_log_head"]
        # The kernel pads as the TCU's own ISO-TP does: 8 bytes, 0xCC.
        frames = [bytes.fromhex(d) for _, i, d in run["frames"] if i == resp]
        assert frames and all(len(f) == 8 for f in frames), {len(f) for f in frames}
        singles = [f for f in frames if f[0] >> 4 == 0]
        assert all(set(f[1 + f[0]:]) <= {0xCC} for f in singles), [f.hex() for f in singles[:5]]
    else:
        assert "kernel's ISO-TP" not in run["tcu_log_head"], run["tcu_log_head"]


def test_session_control_states_the_description_timing_and_refuses_bad_sessions(run):
    s = run["session_extended"]
    assert s["positive"]
    assert s["p2"] == pytest.approx(DESC["timing"]["p2_ms"] / 1000)
    assert s["p2_star"] == pytest.approx(DESC["timing"]["p2_star_ms"] / 1000)
    a = answers(run)
    assert a["session programming"] == "7f1022"  # conditionsNotCorrect: no flashing
    assert a["session 05"] == "7f1012"
    assert a["session short"] == "7f1013"


def test_tester_present_and_its_suppress_bit(run):
    a = answers(run)
    assert a["tester present"] == "7e00"
    assert a["tester present suppressed"] is None
    assert a["tester present 01"] == "7f3e12"
    assert a["tester present long"] == "7f3e13"


def test_functional_requests_are_answered_and_unsupported_ones_stay_silent(run):
    a = answers(run)
    assert a["functional tester present"] == "7e00"
    assert a["functional unsupported"] is None
    assert a["functional 3E 01"] is None
    assert a["unsupported service"] == "7f2311"


def test_read_data_by_identifier_through_udsoncan_codecs(run):
    reads = run["reads"]
    assert all(r["positive"] for r in reads)
    v = reads[0]["values"]
    assert len(v["VIN"]) == 17
    assert v["ActiveDiagnosticSession"] == 3
    assert v["KissPointAngle"] != 0
    assert max(r["values"]["VehicleSpeed"] for r in reads) > 5, "the car drove off during the reads"
    a = answers(run)
    assert a["read unknown DID"] == "7f2231"
    assert a["read odd length"] == "7f2213"


def _decoded(run, name):
    db = load_db()
    m = db.get_message_by_name(name)
    return [(t, m.decode(bytes.fromhex(d), decode_choices=False)) for t, i, d in run["frames"] if i == m.frame_id]


def _heard_near(frames, sig, step):
    """The signal in every frame heard from 10 ms before the request to 10 ms after
    the response, and in the last frame before that: the TCU answers from the copy
    it holds, and when the sender's frame is late (the VM's emulated CPU) that copy
    is older than 10 ms at the request."""
    before = [f[sig] for t, f in frames if t < step["t_req"] - 0.010][-1:]
    return before + [f[sig] for t, f in frames if step["t_req"] - 0.010 <= t <= step["t_resp"] + 0.010]


def test_dids_match_the_cyclic_frames_within_one_cycle(run):
    """Each DID read equals, to the coarser of the two resolutions, the signal of a
    frame heard within one 10 ms cycle of the request-response window, or of the
    last one heard before it."""
    pairs = [("EngineSpeed", "ENG_Status", "ENG_Speed", 0.25),
             ("VehicleSpeed", "DCT_Status", "DCT_VehicleSpeed", 0.25),
             ("GearActual", "TCU_Status", "TCU_GearActual", 0),
             # What TCU_ClutchCmd says, 0 in Open and Position mode (DID 1 N steps).
             ("Clutch1ForceTarget", "TCU_ClutchCmd", "TCU_C1_ForceTarget", 1.0),
             ("Clutch2ForceTarget", "TCU_ClutchCmd", "TCU_C2_ForceTarget", 1.0)]
    for did, msg, sig, res in pairs:
        frames = _decoded(run, msg)
        for r in run["reads"]:
            window = _heard_near(frames, sig, r)
            assert window, f"no {msg} near a read"
            got = r["values"][did]
            assert min(abs(got - x) for x in window) <= res + 1e-9, f"{did} {got} vs {msg}.{sig} {window}"


def test_security_access_lockout_delay_and_unlock_are_exact(run):
    a = answers(run)
    level = DESC["security_level"][0]
    assert a["key without seed"] == "7f2724"
    for i in (1, 2, 3):
        assert a[f"seed {i}"][:4] == "6701" and len(a[f"seed {i}"]) == 4 + 2 * level["seed_bytes"]
        assert a[f"seed {i}"][4:] != "00" * level["seed_bytes"]
    assert [a[f"wrong key {i}"] for i in (1, 2, 3)] == ["7f2735", "7f2735", "7f2736"]
    assert a["seed in delay"] == "7f2737"
    assert a["seed for empty key"][:4] == "6701"
    assert a["empty key"] == "7f2713"
    assert run["unlock"]["positive"], "udsoncan's unlock with the documented key algorithm"
    assert a["seed when unlocked"] == "6701" + "00" * level["seed_bytes"]


def test_s3_falls_back_to_the_default_session(run):
    a = answers(run)
    assert a["seed after 4.5 s"] == "670100000000", "still extended and unlocked"
    assert a["seed after 5.5 s"] == "7f277f", "back in default: 0x27 not supported there"


def test_the_plant_loss_dtc_lifecycle_and_clear(run):
    lost = dict(run["dtcs_plant_lost"])
    assert lost[PLANT_LOST] & TEST_FAILED and lost[PLANT_LOST] & CONFIRMED
    back = dict(run["dtcs_plant_back"])
    assert not back[PLANT_LOST] & TEST_FAILED and back[PLANT_LOST] & CONFIRMED
    a = answers(run)
    assert a["clear unknown group"] == "7f1431"
    assert a["clear short"] == "7f1413"
    assert run["clear"]["positive"]
    # With a MemorySelection byte (udsoncan, ISO 14229-1:2020): another memory is 0x31.
    assert run["clear_other_memory"] == {"positive": False, "code": 0x31}
    assert run["dtc_count_after_clear"] == 0
    assert a["dtc short"] == "7f1913"
    assert a["dtc 42"] == "7f1912"
    supported = bytes.fromhex(a["dtc supported"])
    assert supported[:3] == bytes([0x59, 0x0A, 0xFF]), "all eight status bits available"
    numbers = [int.from_bytes(supported[i:i + 3], "big") for i in range(3, len(supported), 4)]
    assert numbers == sorted(d["number"] for d in DESC["dtc"])


def test_a_confirmed_dtc_ages_out_after_the_described_clean_operation_cycles(run):
    a = answers(run)
    cycles = DESC["fault_memory"]["aging_cycles"]
    for n in range(1, cycles):
        # 59 06 C10000, status: pending cleared, confirmed, failed since the clear,
        # this cycle not completed yet (just after a reset) or passed; record 02 = n.
        resp = bytes.fromhex(a[f"aging counter {n}"])
        assert resp[:5] == bytes([0x59, 0x06, 0xC1, 0x00, 0x00]), resp.hex()
        assert resp[5] & ~0x40 == 0x28 and resp[6:] == bytes([0x02, n]), resp.hex()
    # Aged out: failed since the last clear only, no snapshot; no longer confirmed
    # (another DTC may be: in the VM the driver script's frames can stall).
    assert a["aged out"] == "5904c1000020"
    assert PLANT_LOST not in run["confirmed_after_aging"], [hex(d) for d in run["confirmed_after_aging"]]


def _times(run, name):
    db = load_db()
    fid = db.get_message_by_name(name).frame_id
    return [t for t, i, _ in run["frames"] if i == fid]


def _step(run, name):
    return next(s for s in run["raw"] if s["name"] == name)


def test_ecu_reset_silences_the_tcu_for_its_time_and_keeps_the_fault_memory(run):
    a = answers(run)
    assert a["reset 02"] == "7f1112"
    assert a["reset long"] == "7f1113"
    assert a["hard reset"] == "5101"
    assert a["soft reset"] == "5103"
    assert a["session after reset"] == "62f18601", "default session after the reset"
    after = dict(run["dtcs_after_reset"])
    assert after[PLANT_LOST] & CONFIRMED, "the fault memory survives the reset"
    # The longest gap of TCU_Status around the reset: the description's silence.
    reset = _step(run, "hard reset")
    status = [t for t in _times(run, "TCU_Status") if reset["t_req"] - 0.5 < t < reset["t_resp"] + 1.5]
    gap = max(b - a for a, b in zip(status, status[1:]))
    silence = DESC["reset"]["hard_silence_ms"] / 1000
    assert silence <= gap <= silence + 0.05, gap


def test_communication_control_stops_the_cyclic_frames_and_the_plant_reacts(run):
    a = answers(run)
    assert a["comm control in default"] == "7f287f"
    assert a["comm control 02"] == "7f2812"
    assert a["comm control NM"] == "7f2831"
    assert a["comm control short"] == "7f2813"
    assert a["tx off"] == "6801"
    assert a["read while tx off"] == "62f18603", "diagnostics still answer"
    assert a["tx on"] == "6800"
    off, on = _step(run, "tx off"), _step(run, "tx on")
    cmds = _times(run, "TCU_ClutchCmd")
    assert not [t for t in cmds if off["t_resp"] + 0.02 < t < on["t_req"]], "TCU_ClutchCmd while TX is off"
    assert [t for t in cmds if on["t_resp"] < t < on["t_resp"] + 0.1], "TCU_ClutchCmd back"
    db = load_db()
    diag = db.get_message_by_name("PLANT_Diag")
    lost = [t for t, i, d in run["frames"] if i == diag.frame_id and off["t_req"] < t < on["t_req"]
            and diag.decode(bytes.fromhex(d))["PLANT_Diag_CommandsLost"]]
    assert lost, "the plant saw the TCU's commands lost"


def test_dtc_setting_off_freezes_the_fault_memory(run):
    a = answers(run)
    assert a["dtc setting 03"] == "7f8512"
    assert a["dtc setting long"] == "7f8513"
    assert a["dtc setting off"] == "c502"
    assert a["dtcs with setting off"] == "5902ff", "a plant loss with DTC setting off set no DTC"
    assert a["dtc setting on"] == "c501"


# can-utils' ISO-TP tools need the kernel's ISO-TP: the vcan session only.
@pytest.mark.parametrize("run", [pytest.param("vcan", marks=pytest.mark.vcan)], indirect=True)
def test_can_utils_isotpsend_and_isotprecv_read_the_vin(run):
    data = bytes.fromhex(run["can_utils_vin"].replace(" ", ""))
    assert data[:3] == bytes([0x62, 0xF1, 0x90]) and len(data) == 3 + 17, run["can_utils_vin"]


def test_the_plant_loss_snapshot_is_what_the_tcu_saw_when_the_plant_died(run):
    """0x19 04: speed, gear, phase and time of the first failure, decoded by udsoncan
    with the description's codecs; 0x19 06: the occurrence counter."""
    did = {d["name"]: d["id"] for d in DESC["did"]}
    snap = {int(k): v for k, v in run["snapshot"].items()}
    assert sorted(snap) == sorted(did[n] for n in DESC["snapshot"]["dids"])
    killed = run["plant_killed_at"]
    # The TCU's clock: OperatingTime read at a known wall time.
    r = run["reads"][-1]
    start = (r["t_req"] + r["t_resp"]) / 2 - r["values"]["OperatingTime"]
    failed = start + snap[did["OperatingTime"]]
    # The loss is detected at the supervision timeout after the last status frame.
    assert killed < failed < killed + 0.2, (killed, failed)
    speeds = [(t, f["DCT_VehicleSpeed"]) for t, f in _decoded(run, "DCT_Status") if t < killed]
    assert abs(snap[did["VehicleSpeed"]] - speeds[-1][1]) <= 0.25 + 1e-9, (snap, speeds[-3:])
    gears = [f["TCU_GearActual"] for t, f in _decoded(run, "TCU_Status") if t < failed]
    assert snap[did["GearActual"]] == gears[-1]
    assert run["extended_data"] == {"1": "01", "2": "00"}, "first occurrence since the last clear, not aged"
    a = answers(run)
    assert a["snapshot record 02"] == "7f1931"
    assert a["snapshot short"] == "7f1913"
    assert a["extended record 05"] == "7f1931"


# OBD-II: the TCU's answers as python-OBD (PyPI `obd`, unmodified) reads them: its
# ISO 15765-4 frame parser over the response frames as heard on the bus (an ELM327's
# header-on lines), then its SAE J1979 decoders. python-OBD's own commands expect the
# engine ECU (7E8), so the same command is built again for any ECU.

def _obd_messages(run, step):
    from obd.protocols import ISO_15765_4_11bit_500k

    resp_id = load_db().get_message_by_name("DIAG_TcuPhysResp").frame_id
    s = _step(run, step)
    assert s["resp"], f"{step}: no answer"
    resp = bytes.fromhex(s["resp"])
    heard = [bytes.fromhex(d) for t, i, d in run["frames"]
             if i == resp_id and s["t_req"] - 0.005 <= t <= s["t_resp"] + 0.005]
    # The answer's frames among those heard then (the next request's answer may follow
    # within the slack): its single frame, or its first frame and the consecutive ones.
    if len(resp) <= 7:
        frames = [f for f in heard if f[0] == len(resp) and f[1:1 + len(resp)] == resp][:1]
    else:
        first = next(k for k, f in enumerate(heard)
                     if f[0] >> 4 == 1 and ((f[0] & 0xF) << 8 | f[1]) == len(resp) and f[2:8] == resp[:6])
        cfs = [f for f in heard[first + 1:] if f[0] >> 4 == 2][:-(-(len(resp) - 6) // 7)]
        assert [f[0] & 0xF for f in cfs] == list(range(1, len(cfs) + 1)), cfs
        frames = [heard[first], *cfs]
    assert frames, f"{step}: its answer's frames not heard on {resp_id:03X}"
    lines = [f"{resp_id:03X} " + " ".join(f"{b:02X}" for b in f) for f in frames]
    msgs = ISO_15765_4_11bit_500k(lines)(lines)
    # One message, from ECU #1 of ISO 15765-4's 7E8..7EF: the transmission.
    assert len(msgs) == 1 and msgs[0].tx_id == ISO_15765_4_11bit_500k.TX_ID_TRANSMISSION, (step, lines)
    return msgs, s


def _obd(name, msgs):
    import obd

    c = obd.commands[name]
    return obd.OBDCommand(c.name, c.desc, c.command, c.bytes, c.decode, obd.ECU.ALL, c.fast)(msgs).value


def _obd_steps(run, prefix):
    return [s["name"] for s in run["raw"] if s["name"].startswith(prefix)]


def test_obd_speed_and_rpm_match_the_cyclic_frames_within_one_cycle(run):
    steps = _obd_steps(run, "obd speed rpm")
    assert len(steps) == 5
    speeds = []
    for step in steps:
        msgs, s = _obd_messages(run, step)
        # One request, two PIDs: python-OBD decodes the first (cutting the message to
        # its length); the second by hand.
        data = bytes(msgs[0].data)
        speed = _obd("SPEED", msgs).to("km/h").magnitude
        assert data[0] == 0x41 and data[1] == 0x0D and data[3] == 0x0C, data.hex()
        rpm = (256 * data[4] + data[5]) / 4
        for (value, msg, sig, res) in ((speed, "DCT_Status", "DCT_VehicleSpeed", 0.5),
                                       (rpm, "ENG_Status", "ENG_Speed", 0.25)):
            window = _heard_near(_decoded(run, msg), sig, s)
            assert window, f"no {msg} near {step}"
            assert min(abs(value - x) for x in window) <= res + 1e-9, f"{step}: {value} vs {msg}.{sig} {window}"
        speeds.append(speed)
    assert max(speeds) > 5, "the car drove off during the OBD reads"


def test_obd_rpm_alone_decodes_with_python_obd(run):
    # PID 0C alone is python-OBD's RPM command byte for byte.
    msgs, _ = _obd_messages(run, "obd speed rpm 0")
    data = bytearray(msgs[0].data)
    msgs[0].data = bytearray([0x41]) + data[3:6]
    assert _obd("RPM", msgs).to("rpm").magnitude == (256 * data[4] + data[5]) / 4


def test_obd_gear_pid_a4_matches_tcu_status(run):
    ratios = {}
    for step in _obd_steps(run, "obd gear"):
        msgs, s = _obd_messages(run, step)
        data = bytes(msgs[0].data)
        assert data[:3] == bytes([0x41, 0xA4, 0x03]) and len(data) == 6, data.hex()
        gear, ratio = data[3] >> 4, (256 * data[4] + data[5]) / 1000
        window = _heard_near(_decoded(run, "TCU_Status"), "TCU_GearActual", s)
        assert gear in window, (step, gear, window)
        assert (ratio > 0) == (gear > 0), data.hex()
        ratios.setdefault(gear, set()).add(ratio)
    assert all(len(r) == 1 for r in ratios.values()), ratios
    assert any(g > 0 for g in ratios), "a forward gear engaged during the reads"


def test_obd_supported_pids_as_python_obd_reads_them(run):
    # python-OBD's "PIDs supported" decoder on each 4-byte record: bit k for PID base+1+k.
    served = set()
    for step, bases in (("obd supported", (0x00, 0x20, 0x40)), ("obd supported 60", (0x60, 0x80, 0xA0))):
        msgs, _ = _obd_messages(run, step)
        data = bytes(msgs[0].data)
        assert len(data) == 16, f"{step}: three records, a multi-frame answer"
        for j, base in enumerate(bases):
            assert data[1 + 5 * j] == base, data.hex()
            msgs[0].data = bytearray([0x41, base]) + data[2 + 5 * j:6 + 5 * j]
            bits = _obd("PIDS_A", msgs)
            served |= {base + 1 + k for k, b in enumerate(bits) if b}
    want = {p["id"] for p in DESC["obd"]["pid"]} | {0x20, 0x40, 0x60, 0x80, 0xA0}
    assert served == want, sorted(hex(p) for p in served)


def test_obd_refusals(run):
    a = answers(run)
    assert a["obd unserved pid"] is None, "functional: an ECU without the PID stays silent"
    assert a["obd no pid"] == "7f0112"


def test_obd_dtc_services_list_the_plant_loss_as_python_obd_reads_it(run):
    msgs, _ = _obd_messages(run, "obd 03 none")
    assert _obd("GET_DTC", msgs) == []
    for sid, name in ((0x03, "GET_DTC"), (0x07, "GET_CURRENT_DTC"), (0x0a, None)):
        msgs, _ = _obd_messages(run, f"obd {sid:02x} plant lost")
        if name is None:  # python-OBD has no permanent-DTC command; its DTC decoder applies
            import obd
            codes = obd.decoders.dtc(msgs)
            assert msgs[0].data[0] == 0x4A
        else:
            codes = _obd(name, msgs)
        # C10000 in ISO 15031-6 is U0100, the lost ECM.
        assert ("U0100", "Lost Communication With ECM/PCM A") in codes, (sid, codes)


def test_io_control_is_refused_while_driving_and_checks_its_arguments(run):
    # udsoncan's io_control with the description's codec: 0x22, the car drives in D.
    assert run["io_control_in_d"] == {"positive": False, "code": 0x22}
    a = answers(run)
    assert a["io out of range"] == "7f2f31"
    assert a["io freeze"] == "7f2f31"
    assert a["io in default"] == "7f2f7f"


def _plates_touch(run) -> list[float]:
    """Where the plant's physics puts each clutch's kiss point (its start-up line)."""
    m = re.search(r"the plates touch at ([0-9.]+) rad, ([0-9.]+) rad", run["plant_log_head"])
    assert m, run["plant_log_head"]
    return [float(m.group(1)), float(m.group(2))]


def test_io_control_standing_in_p_through_udsoncan(run):
    # Standing in P: udsoncan's io_control moves clutch 1 to 10 rad (the plant's odd
    # clutch is worn: its plates touch at about 9.3 rad), the plates press, and
    # returnControlToECU is positive.
    assert run["unlock_standing"] == {"positive": True}
    assert run["io_control_standing"] == {"positive": True, "code": 0}
    assert abs(run["io_held"]["angle"] - 10.0) < 0.1, run["io_held"]
    assert run["io_held"]["force"] > 100, run["io_held"]
    assert run["io_return"] == {"positive": True, "code": 0}


def test_learn_kiss_points_through_udsoncan_finds_where_the_plates_touch(run):
    routine = next(r for r in DESC["routine"] if r["name"] == "LearnKissPoints")
    start = run["routine_start"]
    assert start["positive"], start
    record = bytes.fromhex(start["record"])
    # Status 00 (completed), then both kiss points, sint x 0.01 rad.
    assert record[0] == 0x00 and len(record) == 5, start
    learned = [int.from_bytes(record[i:i + 2], "big", signed=True) * 0.01 for i in (1, 3)]
    truth = _plates_touch(run)
    for k in (0, 1):
        assert abs(learned[k] - truth[k]) < 0.1, (learned, truth)
    # Response pending (0x78) at once and every half P2* while it ran (udsoncan's
    # nrc78_callback), then the answer; the routine takes a few seconds.
    half_p2_star = DESC["timing"]["p2_star_ms"] / 2000
    pending = start["pending"]
    assert pending and pending[0] < 0.5, start
    assert len(pending) == 1 + int((start["took"] - 0.1) // half_p2_star), start
    for a, b in zip(pending, pending[1:]):
        assert abs(b - a - half_p2_star) < 0.2, start
    assert run["routine_results"] == {"positive": True, "record": start["record"]}
    # The DIDs of the kiss points in use read what was learned.
    assert [round(x, 2) for x in run["kiss_dids"]] == [round(x, 2) for x in learned]
    a = answers(run)
    rid = f"{routine['id']:04x}"
    assert a["routine locked"] == "7f3133"
    assert a["routine results before start"] == "7f3124"
    assert a["routine stop not running"] == "7f3124"
    assert a["routine unknown"] == "7f3131"
    assert a["routine 04"] == "7f3112"
    assert a["routine with options"] == "7f3113"
    assert a["routine while io control"] == "7f3122"
    assert a["routine stop after"] == "7f3124"
    assert rid == "0201"
    # While the car drives: conditions.
    assert run["routine_in_d"] == {"positive": False, "code": 0x22}


def test_actuator_self_test_through_udsoncan_passes_healthy_actuators(run):
    st = run["self_test"]
    assert st["positive"], st
    record = bytes.fromhex(st["record"])
    # Status 00, then per actuator: verdict, travel time [ms], peak current x 0.01 A.
    assert record[0] == 0x00 and len(record) == 11, st
    for k in (0, 1):
        verdict, travel, peak = record[1 + 5 * k], record[2 + 5 * k:4 + 5 * k], record[4 + 5 * k:6 + 5 * k]
        travel_ms, peak_a = int.from_bytes(travel, "big"), int.from_bytes(peak, "big") * 0.01
        assert verdict == 0, st
        assert 80 <= travel_ms <= 300, st
        assert 4.0 < peak_a <= 8.5, st
    assert st["took"] < 5.0, st
