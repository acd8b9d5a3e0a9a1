"""A diagnostic session against the running `tcu` and `plant`, with third-party
parts only on the tester's side: udsoncan's Client over can-isotp, either can-isotp's
own ISO-TP (CanStack) on a python-can bus, or the Linux kernel's ISO-TP through
can-isotp's socket (``--kernel-isotp``, SocketCAN only). tests/test_uds.py runs it on
python-can's udp_multicast bus inside a private network namespace, and on vcan0 in
the VM with the kernel's ISO-TP; it asserts on the JSON this writes.

What the tester knows of the TCU comes from uds/diagnostics.toml (read here with
tomllib: DID codecs, the key algorithm's parameters), the same file the Rust server
embeds; no project UDS code is used.

    python tests/uds_probe.py --bus udp_multicast:239.74.163.4 --bin-dir target/release --out run.json
    python tests/uds_probe.py --bus socketcan:vcan0 --kernel-isotp --bin-dir target/release --out run.json
    python tests/uds_probe.py --bus dct-sim --bin-dir target/release --out run.json

``--bus dct-sim`` runs the same session against `dct-sim serve` (dct_tools.simlink): the
same cores in lockstep virtual time, udsoncan's Client over can-isotp's ISO-TP logic
stepped with it, the times virtual seconds.

Times are wall-clock seconds: frames carry the kernel's receive stamp (python-can's
``Message.timestamp`` on both buses), requests ``time.time()`` around them.
"""

from __future__ import annotations

import argparse
import json
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import can
import isotp
import udsoncan
from udsoncan.client import Client
from udsoncan.connections import IsoTPSocketConnection, PythonIsoTpConnection
from udsoncan.exceptions import TimeoutException

from dct_tools import die_with_parent, load_db
from dct_tools.drive import E2ESender, Plan, Stats
from dct_tools.simlink import LinkBus, SimIsoTpConnection, SimLink

REPO = Path(__file__).resolve().parents[1]
DESCRIPTION = REPO / "uds" / "diagnostics.toml"
PORT = 43113  # the nodes' default port (their --iface gives only the group)
#: P while the standing part runs (0x2F, LearnKissPoints), then D and 30 % throttle
#: 0.5 s later (`Recorder.drive_off`): the car drives off during the rest of the
#: session, so the DIDs read change.
STANDING = Plan(selector="P", throttle=0.0)
#: The plant's clutch lining wear [mm], odd and even: LearnKissPoints finds each
#: clutch's kiss point where the plant's log says the plates touch.
CLUTCH_WEAR = "0.04,0"


def description() -> dict:
    return tomllib.loads(DESCRIPTION.read_text())


class DidCodec(udsoncan.DidCodec):
    """A DID's physical value from its description entry."""

    def __init__(self, did: dict) -> None:
        self.did = did

    def __len__(self) -> int:
        return self.did["bytes"]

    def encode(self, value, *args, **kwargs) -> bytes:
        """A number as the DID's bytes (for 0x2F's control state)."""
        d = self.did
        raw = round((value - d.get("offset", 0)) / d.get("scale", 1))
        return raw.to_bytes(d["bytes"], "big", signed=d["kind"] == "sint")

    def decode(self, payload: bytes):
        d = self.did
        if d["kind"] == "ascii":
            return payload.decode("ascii")
        raw = int.from_bytes(payload, "big", signed=d["kind"] == "sint")
        return raw * d.get("scale", 1) + d.get("offset", 0)


def key_of(level: dict, seed: bytes) -> bytes:
    """The documented algorithm: rotate_left(seed XOR key_mask, key_rotate)."""
    bits = 8 * level["seed_bytes"]
    mask = (1 << bits) - 1
    x = (int.from_bytes(seed, "big") ^ level["key_mask"]) & mask
    r = level["key_rotate"] % bits
    return (((x << r) | (x >> (bits - r))) & mask).to_bytes(level["seed_bytes"], "big")


def open_bus(bus: str) -> can.BusABC:
    interface, channel = bus.split(":", 1)
    if interface == "udp_multicast":
        return can.Bus(interface=interface, channel=channel, port=PORT)
    return can.Bus(interface=interface, channel=channel)


def drive_off_at(t: float) -> Plan:
    """D from `t` [s of the recorder's time], 30 % throttle 0.5 s later."""
    return Plan(selector="D", throttle=30.0, selector_delay=t, throttle_delay=0.5)


class Recorder(threading.Thread):
    """Drives DRV_Inputs every 10 ms and records every frame heard, with its kernel
    receive stamp."""

    def __init__(self, bus: str, db) -> None:
        super().__init__(daemon=True)
        self.bus = open_bus(bus)
        self.db = db
        self.frames: list[tuple[float, int, str]] = []
        self.stop = threading.Event()
        self.t0 = time.monotonic()
        self.plan = STANDING

    def drive_off(self) -> None:
        """D from now, 30 % throttle 0.5 s later."""
        self.plan = drive_off_at(time.monotonic() - self.t0)

    def run(self) -> None:
        sender = E2ESender(self.bus, self.db, Stats())
        deadline = time.monotonic()
        while not self.stop.is_set():
            now = time.monotonic()
            if now >= deadline:
                sender.send(self.plan.signals(now - self.t0))
                deadline += 0.01
                continue
            m = self.bus.recv(deadline - now)
            if m is not None:
                self.frames.append((m.timestamp, m.arbitration_id, bytes(m.data).hex()))
        self.bus.shutdown()


class SimRecorder:
    """The Recorder in lockstep time (``--bus dct-sim``): DRV_Inputs before every step,
    every frame the TCU and the plant send, stamped in virtual seconds."""

    def __init__(self, link: SimLink, db) -> None:
        self.link = link
        self.frames: list[tuple[float, int, str]] = []
        self.plan = STANDING
        self.t0 = link.now
        sender = E2ESender(LinkBus(link), db, Stats())
        link.before_step(lambda now: sender.send(self.plan.signals(now - self.t0)))
        link.listen(lambda m: self.frames.append((m.timestamp, m.arbitration_id, bytes(m.data).hex())))

    def drive_off(self) -> None:
        """As Recorder.drive_off."""
        self.plan = drive_off_at(self.link.now - self.t0)


class Tester:
    """Raw requests (for the malformed ones) and udsoncan's Client on one ISO-TP link."""

    def __init__(self, bus: str, kernel: bool, db, request: str, desc: dict, link: SimLink | None = None) -> None:
        txid = db.get_message_by_name(request).frame_id
        rxid = db.get_message_by_name("DIAG_TcuPhysResp").frame_id
        addr = isotp.Address(isotp.AddressingMode.Normal_11bits, txid=txid, rxid=rxid)
        self.bus = None
        #: Wall-clock time on a bus, virtual time in lockstep.
        self.clock = time if link is None else link
        if link is not None:
            # can-isotp's ISO-TP without its thread, stepped with virtual time.
            self.conn = SimIsoTpConnection(link, addr, params={"tx_padding": 0x55})
        elif kernel:
            # The kernel's ISO-TP (module can-isotp), unpadded frames (its default).
            self.conn = IsoTPSocketConnection(bus.split(":", 1)[1], addr)
        else:
            self.bus = open_bus(bus)
            stack = isotp.CanStack(self.bus, address=addr, params={"tx_padding": 0x55, "blocking_send": False})
            self.conn = PythonIsoTpConnection(stack)
        level_desc = desc["security_level"][0]
        config = dict(udsoncan.configs.default_client_config)
        config.update({
            "exception_on_negative_response": False,
            "data_identifiers": {d["id"]: DidCodec(d) for d in desc["did"]},
            "input_output": {d["id"]: DidCodec(d) for d in desc["did"] if d.get("io_control")},
            "security_algo": lambda level, seed, params: key_of(level_desc, seed),
            "request_timeout": 2,
            "p2_timeout": 1,
        })
        self.client = Client(self.conn, config=config)
        self.log: list[dict] = []

    def raw(self, name: str, req: bytes, wait: float = 1.0) -> bytes | None:
        """Sends `req`, returns the response (None if none came within `wait` s)."""
        self.conn.empty_rxqueue()
        t = self.clock.time()
        self.conn.send(req)
        # Both testers hear every response on the TCU's one response ID: one to the
        # other tester's last request may still come in; it answers another SID.
        resp, others = None, []
        while (left := t + wait - self.clock.time()) > 0:
            try:
                got = self.conn.wait_frame(timeout=left, exception=True)
            except TimeoutException:
                break
            # (An OBD current-data answer names its first PID: the other tester's
            # answer to another PID is not this one.)
            positive = got and got[0] == req[0] + 0x40 and (req[0] != 0x01 or got[1:2] == req[1:2])
            if got and (positive or got[:2] == bytes([0x7F, req[0]])):
                resp = got
                break
            others.append(got.hex() if got else None)
        self.log.append({"name": name, "req": req.hex(), "resp": resp.hex() if resp else None,
                         "others": others, "t_req": t, "t_resp": self.clock.time()})
        return resp


def standing(t: Tester, desc: dict, out: dict) -> None:
    """What a tester may do only with the car standing in P: 0x2F through udsoncan's
    io_control, and LearnKissPoints through its start_routine (NRC 0x78 while it
    runs) and routine_results."""
    c = t.client
    clock = t.clock
    c.change_session(3)
    routine = next(r for r in desc["routine"] if r["name"] == "LearnKissPoints")
    rid = routine["id"].to_bytes(2, "big")
    t.raw("routine locked", bytes([0x31, 0x01, *rid]))
    out["unlock_standing"] = {"positive": c.unlock_security_access(1).positive}
    t.raw("routine results before start", bytes([0x31, 0x03, *rid]))
    t.raw("routine stop not running", bytes([0x31, 0x02, *rid]))
    t.raw("routine unknown", bytes([0x31, 0x01, 0x12, 0x34]))
    t.raw("routine 04", bytes([0x31, 0x04, *rid]))
    t.raw("routine with options", bytes([0x31, 0x01, *rid, 0x00]))
    motor1 = next(d for d in desc["did"] if d["name"] == "Motor1Angle")
    force1 = next(d for d in desc["did"] if d["name"] == "Clutch1Force")
    r = c.io_control(motor1["id"], control_param=3, values=[10.0])
    out["io_control_standing"] = {"positive": r.positive, "code": r.code}
    clock.sleep(1.5)
    r = c.read_data_by_identifier([motor1["id"], force1["id"]])
    out["io_held"] = {"angle": r.service_data.values[motor1["id"]], "force": r.service_data.values[force1["id"]]}
    t.raw("routine while io control", bytes([0x31, 0x01, *rid]))
    r = c.io_control(motor1["id"], control_param=0)
    out["io_return"] = {"positive": r.positive, "code": r.code}
    clock.sleep(0.5)
    pending: list[float] = []
    c.config["nrc78_callback"] = lambda: pending.append(clock.time())
    # The routine takes seconds: the overall timeout is P2* per 0x78, not 2 s.
    c.config["request_timeout"] = 30
    t_start = clock.time()
    r = c.start_routine(routine["id"])
    t_end = clock.time()
    c.config["request_timeout"] = 2
    c.config["nrc78_callback"] = None
    out["routine_start"] = {"positive": r.positive, "record": r.service_data.routine_status_record.hex(),
                            "pending": [p - t_start for p in pending], "took": t_end - t_start}
    r = c.get_routine_result(routine["id"])
    out["routine_results"] = {"positive": r.positive, "record": r.service_data.routine_status_record.hex()}
    names = routine["results"]
    ids = [next(d["id"] for d in desc["did"] if d["name"] == n) for n in names]
    r = c.read_data_by_identifier(ids)
    out["kiss_dids"] = [r.service_data.values[i] for i in ids]
    t.raw("routine stop after", bytes([0x31, 0x02, *rid]))
    # The actuator self-test (healthy actuators): pending, then its figures.
    self_test = next(r for r in desc["routine"] if r["name"] == "ActuatorSelfTest")
    c.config["request_timeout"] = 30
    t_start = clock.time()
    r = c.start_routine(self_test["id"])
    c.config["request_timeout"] = 2
    out["self_test"] = {"positive": r.positive, "record": r.service_data.routine_status_record.hex(),
                        "took": clock.time() - t_start}


def session(t: Tester, fn: Tester, desc: dict, start_plant, kill_plant, out: dict) -> None:
    c = t.client
    clock = t.clock
    r = c.change_session(3)
    out["session_extended"] = {"positive": r.positive, "p2": r.service_data.p2_server_max,
                               "p2_star": r.service_data.p2_star_server_max}
    t.raw("session programming", bytes([0x10, 0x02]))
    t.raw("session 05", bytes([0x10, 0x05]))
    t.raw("session short", bytes([0x10]))
    t.raw("tester present", bytes([0x3E, 0x00]))
    t.raw("tester present suppressed", bytes([0x3E, 0x80]), wait=0.5)
    t.raw("tester present 01", bytes([0x3E, 0x01]))
    t.raw("tester present long", bytes([0x3E, 0x00, 0x00]))
    # DIDs by name through udsoncan's codecs, several in one request.
    names = ["VIN", "EngineSpeed", "VehicleSpeed", "GearActual", "ActiveDiagnosticSession", "KissPointAngle",
             "OperatingTime", "Clutch1ForceTarget", "Clutch2ForceTarget"]
    ids = [next(d["id"] for d in desc["did"] if d["name"] == n) for n in names]
    reads = []
    for _ in range(10):
        t_req = clock.time()
        r = c.read_data_by_identifier(ids)
        reads.append({"t_req": t_req, "t_resp": clock.time(), "positive": r.positive,
                      "values": {n: r.service_data.values[i] for n, i in zip(names, ids)}})
        clock.sleep(0.3)
    out["reads"] = reads
    # OBD-II as a scan tool asks (functionally), while the car drives: speed and rpm,
    # the gear (PID A4), the "PIDs supported" chain (physically: a multi-frame answer,
    # whose flow control a functional tester would send where the TCU does not listen).
    for i in range(5):
        fn.raw(f"obd speed rpm {i}", bytes([0x01, 0x0D, 0x0C]))
        fn.raw(f"obd gear {i}", bytes([0x01, 0xA4]))
        clock.sleep(0.2)
    t.raw("obd supported", bytes([0x01, 0x00, 0x20, 0x40]))
    t.raw("obd supported 60", bytes([0x01, 0x60, 0x80, 0xA0]))
    fn.raw("obd unserved pid", bytes([0x01, 0x05]), wait=0.5)
    t.raw("obd no pid", bytes([0x01]))
    fn.raw("obd 03 none", bytes([0x03]))
    t.raw("read unknown DID", bytes([0x22, 0x12, 0x34]))
    t.raw("read odd length", bytes([0x22, 0xF1]))
    # SecurityAccess: the lockout sequence, then udsoncan's own unlock.
    t.raw("key without seed", bytes([0x27, 0x02, 0, 0, 0, 0]))
    for i in (1, 2, 3):
        t.raw(f"seed {i}", bytes([0x27, 0x01]))
        t.raw(f"wrong key {i}", bytes([0x27, 0x02, 0, 0, 0, 0]))
    t.raw("seed in delay", bytes([0x27, 0x01]))
    delay_start = clock.monotonic()
    while clock.monotonic() < delay_start + desc["security_level"][0]["delay_ms"] / 1000 + 0.2:
        t.raw("keep extended", bytes([0x3E, 0x80]), wait=0.2)
        clock.sleep(1.0)
    t.raw("seed for empty key", bytes([0x27, 0x01]))
    t.raw("empty key", bytes([0x27, 0x02]))
    r = c.unlock_security_access(1)
    out["unlock"] = {"positive": r.positive}
    # InputOutputControlByIdentifier through udsoncan: a clutch adjustment while the
    # car drives in D is refused (conditions); out of range and freeze are 0x31.
    motor1 = next(d for d in desc["did"] if d["name"] == "Motor1Angle")
    r = c.io_control(motor1["id"], control_param=3, values=[10.0])
    out["io_control_in_d"] = {"positive": r.positive, "code": r.code}
    t.raw("io out of range", bytes([0x2F, *motor1["id"].to_bytes(2, "big"), 0x03, 0x0F, 0xA0]))
    t.raw("io freeze", bytes([0x2F, *motor1["id"].to_bytes(2, "big"), 0x02]))
    t.raw("seed when unlocked", bytes([0x27, 0x01]))
    # S3: 4.5 s of silence keeps extended (and unlocked), 5.5 s does not.
    clock.sleep(4.5)
    t.raw("seed after 4.5 s", bytes([0x27, 0x01]))
    clock.sleep(5.5)
    t.raw("seed after 5.5 s", bytes([0x27, 0x01]))
    t.raw("io in default", bytes([0x2F, *motor1["id"].to_bytes(2, "big"), 0x03, 0x03, 0xE8]))
    # Functional addressing (DIAG_FunctionalReq), answered on DIAG_TcuPhysResp. (The
    # functional tester's stack also hears the TCU's flow control meant for the
    # physical one, and logs "Received a FlowControl message while transmission was
    # Idle": two testers on one response ID.)
    fn.raw("functional tester present", bytes([0x3E, 0x00]))
    fn.raw("functional unsupported", bytes([0x23, 0x14, 0xFF, 0x00]), wait=0.5)
    fn.raw("functional 3E 01", bytes([0x3E, 0x01]), wait=0.5)
    # DTCs: the plant killed, back, and a clear.
    t.raw("dtc count", bytes([0x19, 0x01, 0xFF]))
    t.raw("dtc supported", bytes([0x19, 0x0A]))
    t.raw("dtc short", bytes([0x19, 0x02]))
    t.raw("dtc 42", bytes([0x19, 0x42, 0xFF]))
    kill_plant()
    out["plant_killed_at"] = clock.time()
    clock.sleep(1.0)
    r = c.get_dtc_by_status_mask(0xFF)
    out["dtcs_plant_lost"] = [(d.id, d.status.get_byte_as_int()) for d in r.service_data.dtcs]
    # Its snapshot (udsoncan decodes the DIDs with the description's codecs) and its
    # occurrence counter.
    r = c.get_dtc_snapshot_by_dtc_number(0xC10000, record_number=desc["snapshot"]["record"])
    out["snapshot"] = {s.did: s.data for d in r.service_data.dtcs for s in d.snapshots}
    r = c.get_dtc_extended_data_by_dtc_number(0xC10000, record_number=0xFF,
                                              data_size=desc["extended_data"][0]["bytes"])
    out["extended_data"] = {e.record_number: e.raw_data.hex() for d in r.service_data.dtcs
                            for e in d.extended_data}
    t.raw("snapshot record 02", bytes([0x19, 0x04, 0xC1, 0x00, 0x00, 0x02]))
    t.raw("snapshot short", bytes([0x19, 0x04, 0xC1, 0x00, 0x00]))
    t.raw("extended record 05", bytes([0x19, 0x06, 0xC1, 0x00, 0x00, 0x05]))
    for sid in (0x03, 0x07, 0x0A):
        fn.raw(f"obd {sid:02x} plant lost", bytes([sid]))
    start_plant()
    clock.sleep(3.0)
    r = c.get_dtc_by_status_mask(0xFF)
    out["dtcs_plant_back"] = [(d.id, d.status.get_byte_as_int()) for d in r.service_data.dtcs]
    # ECUReset: the fault memory survives, the session does not.
    t.raw("reset 02", bytes([0x11, 0x02]))
    t.raw("reset long", bytes([0x11, 0x01, 0x00]))
    c.change_session(3)
    t.raw("hard reset", bytes([0x11, 0x01]))
    clock.sleep(1.0)
    r = c.get_dtc_by_status_mask(0xFF)
    out["dtcs_after_reset"] = [(d.id, d.status.get_byte_as_int()) for d in r.service_data.dtcs]
    t.raw("session after reset", bytes([0x22, 0xF1, 0x86]))
    t.raw("soft reset", bytes([0x11, 0x03]))
    clock.sleep(0.5)
    # Aging: the loss's cycle ended at the hard reset, a clean one at the soft reset;
    # each further clean cycle ages the confirmed DTC by one, out at aging_cycles.
    for n in range(1, desc["fault_memory"]["aging_cycles"]):
        t.raw(f"aging counter {n}", bytes([0x19, 0x06, 0xC1, 0x00, 0x00, 0x02]))
        t.raw(f"soft reset {n}", bytes([0x11, 0x03]))
        clock.sleep(0.5)
    t.raw("aged out", bytes([0x19, 0x04, 0xC1, 0x00, 0x00, 0x01]))
    r = c.get_dtc_by_status_mask(0x08)
    out["confirmed_after_aging"] = [d.id for d in r.service_data.dtcs]
    t.raw("clear unknown group", bytes([0x14, 0xC1, 0x23, 0x00]))
    t.raw("clear short", bytes([0x14, 0xFF, 0xFF]))
    # MemorySelection (ISO 14229-1:2020, udsoncan's default standard): another memory
    # is out of range, the TCU's own (the description's) clears.
    r = c.clear_dtc(0xFFFFFF, memory_selection=desc["fault_memory"]["memory_selection"] + 1)
    out["clear_other_memory"] = {"positive": r.positive, "code": r.code}
    r = c.clear_dtc(0xFFFFFF, memory_selection=desc["fault_memory"]["memory_selection"])
    out["clear"] = {"positive": r.positive}
    # Failed since the clear, none; FF would add those whose tests have not completed.
    r = c.get_number_of_dtc_by_status_mask(0x2F)
    out["dtc_count_after_clear"] = r.service_data.dtc_count
    t.raw("unsupported service", bytes([0x23, 0x14, 0xFF, 0x00]))
    # LearnKissPoints while the car drives: conditions.
    c.change_session(3)
    c.unlock_security_access(1)
    r = c.start_routine(next(x["id"] for x in desc["routine"] if x["name"] == "LearnKissPoints"))
    out["routine_in_d"] = {"positive": r.positive, "code": r.code}
    c.change_session(1)
    # CommunicationControl: the TCU's cyclic frames stop; the plant's supervision reacts.
    t.raw("comm control in default", bytes([0x28, 0x01, 0x01]))
    c.change_session(3)
    t.raw("comm control 02", bytes([0x28, 0x02, 0x01]))
    t.raw("comm control NM", bytes([0x28, 0x01, 0x02]))
    t.raw("comm control short", bytes([0x28, 0x00]))
    t.raw("tx off", bytes([0x28, 0x01, 0x01]))
    clock.sleep(1.0)
    t.raw("read while tx off", bytes([0x22, 0xF1, 0x86]))
    t.raw("tx on", bytes([0x28, 0x00, 0x01]))
    clock.sleep(1.0)
    # ControlDTCSetting off: a plant loss meanwhile changes no DTC.
    t.raw("dtc setting 03", bytes([0x85, 0x03]))
    t.raw("dtc setting long", bytes([0x85, 0x01, 0xFF]))
    t.raw("dtc setting off", bytes([0x85, 0x02]))
    kill_plant()
    clock.sleep(1.0)
    t.raw("dtcs with setting off", bytes([0x19, 0x02, 0x2F]))
    t.raw("dtc setting on", bytes([0x85, 0x01]))
    start_plant()
    clock.sleep(1.0)


def can_utils_read(db, iface: str) -> str:
    """can-utils' isotpsend/isotprecv (on the kernel's ISO-TP) read the VIN: what
    isotprecv prints, space-separated hex."""
    req = f"{db.get_message_by_name('DIAG_TcuPhysReq').frame_id:X}"
    resp = f"{db.get_message_by_name('DIAG_TcuPhysResp').frame_id:X}"
    # isotprecv receives on -s's reply ID: source = the tester's request ID.
    recv = subprocess.Popen(["isotprecv", "-s", req, "-d", resp, iface], stdout=subprocess.PIPE, text=True)
    time.sleep(0.2)
    subprocess.run(["isotpsend", "-s", req, "-d", resp, iface], input="22 F1 90\n", text=True, check=True)
    try:
        out, _ = recv.communicate(timeout=5)
    except subprocess.TimeoutExpired:
        recv.kill()
        out, _ = recv.communicate()
    return out.strip()


def run_all(t: Tester, fn: Tester, rec, desc: dict, start_plant, kill_plant, out: dict) -> None:
    """The whole session: standing in P, then driving off in D."""
    with t.client:  # opens and closes t.conn
        standing(t, desc, out)
        rec.drive_off()
        t.clock.sleep(2.0)
        session(t, fn, desc, start_plant, kill_plant, out)


def lockstep(args, db, desc: dict) -> dict:
    """The session against `dct-sim serve` in lockstep virtual time: the same TCU and
    plant cores, no bus; the candump log of every frame next to the output."""
    err_log = args.out.with_suffix(".dct-sim.log")
    out: dict = {"udsoncan": getattr(udsoncan, "__version__", "?")}
    with err_log.open("w") as err:
        link = SimLink(args.bin_dir / "dct-sim",
                       ["--clutch-wear", CLUTCH_WEAR, "--out", str(args.out.with_suffix(".candump.log"))], stderr=err)
        try:
            rec = SimRecorder(link, db)
            link.sleep(2.0)  # as on a bus: the nodes up, the driver in P
            t = Tester(args.bus, False, db, "DIAG_TcuPhysReq", desc, link)
            fn = Tester(args.bus, False, db, "DIAG_FunctionalReq", desc, link)
            fn.conn.open()
            run_all(t, fn, rec, desc, lambda: link.plant(True), lambda: link.plant(False), out)
            fn.conn.close()
        finally:
            out["rc"] = {"dct-sim": link.close()}
    out["raw"] = t.log + fn.log
    out["frames"] = rec.frames
    text = err_log.read_text()
    out["tcu_log_tail"] = text[-3000:]
    out["tcu_log_head"] = text[:3000]
    out["plant_log_head"] = text[:3000]
    return out


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--bin-dir", type=Path, required=True)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--bus", default="udp_multicast:239.74.163.4",
                   help="python-can INTERFACE:CHANNEL: udp_multicast:GROUP or socketcan:IFACE; or dct-sim: "
                        "BIN_DIR/dct-sim serve in lockstep virtual time, no bus")
    p.add_argument("--rt-priority", type=int, default=0, metavar="N",
                   help="run tcu and plant SCHED_FIFO N (chrt -f) where allowed; 0: normal priority")
    p.add_argument("--kernel-isotp", action="store_true",
                   help="the tester on the kernel's ISO-TP (SocketCAN only) instead of can-isotp's")
    args = p.parse_args()
    interface, _, channel = args.bus.partition(":")
    if interface == "dct-sim":
        if args.kernel_isotp:
            p.error("--kernel-isotp needs a socketcan bus")
        args.out.write_text(json.dumps(lockstep(args, load_db(), description())))
        return 0
    names = [n for _, n in socket.if_nameindex()]
    if interface == "udp_multicast" and names != ["lo"]:
        print(f"refusing to send multicast: interfaces {names}, expected only lo", file=sys.stderr)
        return 3
    if args.kernel_isotp and interface != "socketcan":
        p.error("--kernel-isotp needs a socketcan bus")
    db = load_db()
    desc = description()
    iface = channel if interface == "socketcan" else args.bus
    logs = {n: args.out.with_suffix(f".{n}.log") for n in ("plant", "tcu")}
    procs: dict[str, subprocess.Popen] = {}
    rt = ["chrt", "-f", str(args.rt_priority)] if args.rt_priority else []
    if rt and subprocess.run([*rt, "true"], capture_output=True).returncode != 0:
        print(f"uds_probe: {' '.join(rt)} not allowed here: the nodes run at normal priority", file=sys.stderr)
        rt = []

    def start(name: str) -> None:
        extra = ["--clutch-wear", CLUTCH_WEAR] if name == "plant" else []
        procs[name] = subprocess.Popen([*rt, str(args.bin_dir / name), "--iface", iface, *extra],
                                       stderr=logs[name].open("a"), preexec_fn=die_with_parent)

    def kill_plant() -> None:
        procs["plant"].kill()
        procs["plant"].wait()

    start("plant")
    start("tcu")
    rec = Recorder(args.bus, db)
    rec.start()
    time.sleep(2.0)  # the nodes up, the driver in P
    # The testers' buses only now: a socket nobody reads fills up and drops what comes.
    t = Tester(args.bus, args.kernel_isotp, db, "DIAG_TcuPhysReq", desc)
    fn = Tester(args.bus, args.kernel_isotp, db, "DIAG_FunctionalReq", desc)
    out: dict = {"udsoncan": udsoncan.__version__ if hasattr(udsoncan, "__version__") else "?"}
    try:
        fn.conn.open()
        if args.kernel_isotp:
            out["can_utils_vin"] = can_utils_read(db, channel)
        run_all(t, fn, rec, desc, lambda: start("plant"), kill_plant, out)
    finally:
        rec.stop.set()
        rec.join(5)
        fn.conn.close()
        for pr in procs.values():
            if pr.poll() is None:
                pr.send_signal(signal.SIGTERM)
        out["rc"] = {n: pr.wait(5) for n, pr in procs.items()}
        for tester in (t, fn):
            if tester.bus is not None:
                tester.bus.shutdown()
    out["raw"] = t.log + fn.log
    out["frames"] = rec.frames
    out["tcu_log_tail"] = logs["tcu"].read_text()[-3000:]
    out["tcu_log_head"] = logs["tcu"].read_text()[:3000]
    out["plant_log_head"] = logs["plant"].read_text()[:3000]
    args.out.write_text(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
