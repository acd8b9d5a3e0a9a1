"""One run of `plant` and `tcu` on python-can's udp_multicast bus, with python-can
4.x (unmodified) as the driver and the listener; tests/test_udp_multicast.py runs
it inside a private network namespace and asserts on the JSON it writes.

Refuses to run unless the only network interface is loopback: multicast follows
the routing table, and here it must not leave the machine.

    python tests/udp_multicast_probe.py --bin-dir target/release --out run.json
"""

from __future__ import annotations

import argparse
import json
import re
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import can
from can.interfaces.udp_multicast.bus import GeneralPurposeUdpMulticastBus
from can.interfaces.udp_multicast.utils import pack_message

from dct_tools import die_with_parent, load_db
from dct_tools.drive import E2ESender, Plan, Stats

PORT = 43113
#: The driver's timeline: P, then D at 1.0 s, 25 % throttle from 1.5 s.
PLAN = Plan(selector="D", throttle=25.0, selector_delay=1.0, throttle_delay=0.5)
#: What is sent at the end to check the nodes' malformed/FD/error counts: 3 datagrams
#: python-can's receivers also refuse, one FD frame, one error frame.
MALFORMED = 3


def stop_line(stderr: str) -> dict[str, int]:
    """The `key=value` numbers of the node's "stopped" log line."""
    for line in stderr.splitlines():
        if " stopped " in line:
            return {k: int(v) for k, v in re.findall(r"(\w+)=(\d+)", line)}
    return {}


def wait_for_senders(listener: can.BusABC, ids: set[int], timeout: float) -> None:
    """Until a frame of each ID in `ids` has been seen (the nodes are up)."""
    seen: set[int] = set()
    end = time.monotonic() + timeout
    while not ids <= seen and time.monotonic() < end:
        m = listener.recv(0.1)
        if m is not None:
            seen.add(m.arbitration_id)
    if not ids <= seen:
        raise SystemExit(f"no frames from the nodes within {timeout} s: saw {sorted(seen)}")


def drive(bus: can.BusABC, raw: GeneralPurposeUdpMulticastBus, db, duration: float) -> dict:
    """Sends DRV_Inputs every 10 ms for `duration` s while recording what the
    python-can bus and the raw socket receive."""
    stats = Stats()
    sender = E2ESender(bus, db, stats)
    frames, datagrams = [], []
    t0 = time.monotonic()
    wall0 = time.time()
    deadline = t0
    while True:
        now = time.monotonic()
        if now >= t0 + duration:
            break
        if now >= deadline:
            sender.send(PLAN.signals(now - t0))
            deadline += 0.01
            continue
        ready, _, _ = select.select([bus.fileno(), raw.fileno()], [], [], deadline - now)
        if bus.fileno() in ready:
            m = bus.recv(0)
            if m is not None:
                frames.append({
                    "t": m.timestamp - wall0,
                    "id": m.arbitration_id,
                    "extended": m.is_extended_id,
                    "remote": m.is_remote_frame,
                    "dlc": m.dlc,
                    "data": bytes(m.data).hex(),
                })
        if raw.fileno() in ready:
            got = raw.recv(0)
            if got is not None:
                data, sender_addr, ts = got
                datagrams.append({"hex": data.hex(), "from": list(sender_addr[:2]), "t": ts})
    return {"frames": frames, "datagrams": datagrams, "driver_sent": stats.sent,
            "driver_send_errors": stats.send_errors, "wall0": wall0}


def inject(raw: GeneralPurposeUdpMulticastBus, drv_id: int) -> None:
    """Datagrams the nodes must count and drop, without stopping."""
    raw.send(b"\xc1 not msgpack")
    raw.send(bytes([0x93, 1, 2, 3]))  # a msgpack array, not a map
    # dlc 7 with 8 data bytes: python-can's Message(check=True) refuses it too
    raw.send(pack_message(can.Message(arbitration_id=drv_id, is_extended_id=False, dlc=7, data=bytes(8))))
    raw.send(pack_message(can.Message(arbitration_id=drv_id, is_extended_id=False, is_fd=True, data=bytes(12))))
    raw.send(pack_message(can.Message(arbitration_id=0x4, is_error_frame=True, dlc=8, data=bytes(8))))


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--bin-dir", type=Path, required=True)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--group", default="239.74.163.2")
    p.add_argument("--duration", type=float, default=5.0)
    p.add_argument("--node-prefix", default="[]", metavar="JSON",
                   help="argv put in front of each node's command (e.g. [\"chrt\", \"-f\", \"60\"])")
    args = p.parse_args()

    names = [n for _, n in socket.if_nameindex()]
    if names != ["lo"]:
        print(f"refusing to send multicast: interfaces {names}, expected only lo "
              "(run in `unshare --net`)", file=sys.stderr)
        return 3

    db = load_db()
    iface = f"udp_multicast:{args.group}"
    bus = can.Bus(interface="udp_multicast", channel=args.group, port=PORT)
    raw = GeneralPurposeUdpMulticastBus(args.group, PORT, 1)
    logs = {n: args.out.with_suffix(f".{n}.log") for n in ("plant", "tcu")}
    events = args.out.with_suffix(".events.jsonl")
    events.unlink(missing_ok=True)
    rt = json.loads(args.node_prefix)
    procs = {
        "plant": subprocess.Popen([*rt, str(args.bin_dir / "plant"), "--iface", iface],
                                  stderr=logs["plant"].open("w"), preexec_fn=die_with_parent),
        "tcu": subprocess.Popen([*rt, str(args.bin_dir / "tcu"), "--iface", iface, "--events", str(events)],
                                stderr=logs["tcu"].open("w"), preexec_fn=die_with_parent),
    }
    result: dict = {"python_can": can.__version__}
    try:
        tcu_id = db.get_message_by_name("TCU_Status").frame_id
        plant_id = db.get_message_by_name("ACT1_Status").frame_id
        wait_for_senders(bus, {tcu_id, plant_id}, 10.0)
        result.update(drive(bus, raw, db, args.duration))
        bus.shutdown()  # python-can's receive would raise on what comes next
        inject(raw, db.get_message_by_name("DRV_Inputs").frame_id)
        time.sleep(0.3)
        result["alive_after_injection"] = {n: pr.poll() is None for n, pr in procs.items()}
    finally:
        for pr in procs.values():
            if pr.poll() is None:
                pr.send_signal(signal.SIGTERM)
        for n, pr in procs.items():
            try:
                result.setdefault("rc", {})[n] = pr.wait(5)
            except subprocess.TimeoutExpired:
                pr.kill()
                result.setdefault("rc", {})[n] = pr.wait()
        raw.shutdown()
    result["stop"] = {n: stop_line(logs[n].read_text()) for n in procs}
    result["stderr_tail"] = {n: logs[n].read_text()[-2000:] for n in procs}
    result["malformed_warnings"] = {n: logs[n].read_text().count("dropped a malformed datagram") for n in procs}
    result["events"] = [json.loads(line) for line in events.read_text().splitlines()] if events.exists() else []
    args.out.write_text(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
