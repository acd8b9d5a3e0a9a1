"""dct-diag: a diagnostic tester for the TCU, on python-can, can-isotp and udsoncan.

What it knows of the TCU comes from ``uds/diagnostics.toml`` (DIDs by name, their
scaling, the DTC names, the SecurityAccess key algorithm): the file the TCU's server
embeds.

    dct-diag list                               the DIDs and DTCs of the description
    dct-diag read VIN EngineSpeed VehicleSpeed  DIDs by name ("all": every DID)
    dct-diag dtc                                the DTCs with their status bits
    dct-diag clear                              ClearDiagnosticInformation (all DTCs)
    dct-diag reset hard                         ECUReset
    dct-diag raw 22F190                         any request, hex in, hex out
    dct-diag --unlock read KissPointAngle       extended session and SecurityAccess first
    dct-diag --unlock routine LearnKissPoints   RoutineControl: start (waits while the
                                                TCU answers "response pending"), stop,
                                                results; prints the status and results

Every command runs in one connection: a session or an unlock lasts until the command
ends (then the TCU's S3 timer returns it to the default session after 5 s).

Exit status: 0 positive response; 1 negative response (the NRC is printed); 2 bad
usage or bus error; 3 no response.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from dct_tools import default_channel, diagnostics

#: ISO 14229-1 DTC status bits, bit 0 first.
STATUS_BITS = ["testFailed", "testFailedThisOperationCycle", "pendingDTC", "confirmedDTC",
               "testNotCompletedSinceLastClear", "testFailedSinceLastClear",
               "testNotCompletedThisOperationCycle", "warningIndicatorRequested"]


def security_key(level: dict[str, Any], seed: bytes) -> bytes:
    """The description's key algorithm: rotate_left(seed XOR key_mask, key_rotate)."""
    bits = 8 * level["seed_bytes"]
    mask = (1 << bits) - 1
    x = (int.from_bytes(seed, "big") ^ level["key_mask"]) & mask
    r = level["key_rotate"] % bits
    return ((((x << r) | (x >> (bits - r))) & mask) if r else x).to_bytes(level["seed_bytes"], "big")


def decode_did(did: dict[str, Any], payload: bytes) -> Any:
    """A DID's value from its bytes, by its description entry."""
    if did["kind"] == "ascii":
        return payload.decode("ascii", errors="replace").rstrip()
    raw = int.from_bytes(payload, "big", signed=did["kind"] == "sint")
    # Rounded to well below the scale's step: 831 x 0.01 prints as 8.31.
    return round(raw * did.get("scale", 1) + did.get("offset", 0), 9)


#: The first byte of a routine's status record (uds/diagnostics.toml, service 0x31).
ROUTINE_STATUS = {0x00: "completed", 0x01: "running", 0x02: "stopped", 0x03: "failed (not found)",
                  0x04: "aborted (conditions)"}
#: How long a routine may run: each "response pending" (NRC 0x78) gives P2* more,
#: up to this in all [s].
ROUTINE_TIMEOUT = 60.0

#: testFailed, ...ThisOperationCycle, pendingDTC, confirmedDTC, ...SinceLastClear.
FAILED_MASK = 0x2F


def status_names(status: int) -> list[str]:
    return [name for i, name in enumerate(STATUS_BITS) if status >> i & 1]


def _codec(did: dict[str, Any]):
    import udsoncan

    class Codec(udsoncan.DidCodec):
        def __len__(self) -> int:
            return did["bytes"]

        def encode(self, *args, **kwargs) -> bytes:
            raise NotImplementedError("dct-diag does not write DIDs")

        def decode(self, payload: bytes) -> Any:
            return decode_did(did, payload)

    return Codec()


def _status_mask(text: str) -> int:
    try:
        mask = int(text, 16)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not hex: {text!r}") from None
    if not 0 <= mask <= 0xFF:
        raise argparse.ArgumentTypeError(f"a status mask is one byte, not {text}")
    return mask


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dct-diag", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="Commands: list, read NAME..., dtc, clear [GROUP], reset hard|soft, "
                                       "routine NAME [start|stop|results], raw HEX. "
                                       "Exit status: 0 positive, 1 negative response, 2 usage or bus error, "
                                       "3 no response.")
    p.add_argument("--interface", default="socketcan", help="python-can interface (default socketcan)")
    p.add_argument("--channel", help="python-can channel (default vcan0; python-can's IPv4 group for udp_multicast)")
    p.add_argument("--kernel-isotp", action="store_true",
                   help="use the kernel's ISO-TP (socketcan only) instead of can-isotp's own")
    p.add_argument("--unlock", action="store_true", help="extended session and SecurityAccess level 1 first")
    p.add_argument("--timeout", type=float, default=2.0, help="seconds to wait for a response (default 2)")
    p.add_argument("--mask", type=_status_mask, default=FAILED_MASK, metavar="HEX",
                   help="dtc: the status mask of 0x19 02 (default 2F: DTCs that failed since the last "
                        "clear; FF adds those whose tests are only not completed)")
    p.add_argument("command", choices=["list", "read", "dtc", "clear", "reset", "routine", "raw"])
    p.add_argument("args", nargs="*")
    return p


def _list(desc: dict[str, Any]) -> int:
    for d in desc["did"]:
        print(f"{d['id']:04X}  {d['name']:26} {d.get('unit', '')}".rstrip())
    for d in desc["dtc"]:
        print(f"{d['number']:06X}  {d['name']:26} {d['monitor']}")
    for r in desc.get("routine", []):
        print(f"{r['id']:04X}  {r['name']:26} routine: {', '.join(r.get('results', []))}")
    return 0


def _routine(args, desc: dict[str, Any], client) -> int:
    """RoutineControl of a described routine by name; prints its status record."""
    routines = {r["name"]: r for r in desc.get("routine", [])}
    name, *action = args.args or [""]
    action = action or ["start"]
    if name not in routines or action[0] not in ("start", "stop", "results") or len(action) > 1:
        print(f"dct-diag: routine {' | '.join(routines)} [start|stop|results]", file=sys.stderr)
        return 2
    rid = routines[name]["id"]
    if action[0] == "start":
        # udsoncan waits P2* after each NRC 0x78, within the overall request timeout.
        client.config["request_timeout"] = ROUTINE_TIMEOUT
        r = client.start_routine(rid)
    elif action[0] == "stop":
        r = client.stop_routine(rid)
    else:
        r = client.get_routine_result(rid)
    if not r.positive:
        return _negative(r, name)
    record = r.service_data.routine_status_record or b""
    status = record[0] if record else None
    print(f"{name}: {ROUTINE_STATUS.get(status, f'status {status}')}")
    by_name = {d["name"]: d for d in desc["did"]}
    at = 1
    for res in routines[name].get("results", []):
        d = by_name[res]
        print(f"{res} = {decode_did(d, record[at:at + d['bytes']])} {d.get('unit', '')}".rstrip())
        at += d["bytes"]
    return 0


def _connection(args, db):
    import isotp
    from udsoncan.connections import IsoTPSocketConnection, PythonIsoTpConnection

    txid = db.get_message_by_name("DIAG_TcuPhysReq").frame_id
    rxid = db.get_message_by_name("DIAG_TcuPhysResp").frame_id
    addr = isotp.Address(isotp.AddressingMode.Normal_11bits, txid=txid, rxid=rxid)
    channel = args.channel or default_channel(args.interface)
    if args.kernel_isotp:
        return IsoTPSocketConnection(channel, addr), None
    import can

    bus = can.Bus(interface=args.interface, channel=channel)
    return PythonIsoTpConnection(isotp.CanStack(bus, address=addr)), bus


def _run(args, desc: dict[str, Any], client) -> int:
    """The command on an open client; the exit status."""
    from udsoncan import Request, services

    by_name = {d["name"]: d for d in desc["did"]}
    if args.unlock:
        client.change_session(services.DiagnosticSessionControl.Session.extendedDiagnosticSession)
        r = client.unlock_security_access(desc["security_level"][0]["id"])
        if not r.positive:
            return _negative(r)
    if args.command == "read":
        names = list(by_name) if args.args == ["all"] else args.args
        unknown = [n for n in names if n not in by_name]
        if not names or unknown:
            print(f"dct-diag: unknown DID {unknown or '(none given)'}; `dct-diag list` names them", file=sys.stderr)
            return 2
        status = 0
        for n in names:  # one by one: a DID of another session alone gets its NRC
            r = client.read_data_by_identifier(by_name[n]["id"])
            if r.positive:
                print(f"{n} = {r.service_data.values[by_name[n]['id']]} {by_name[n].get('unit', '')}".rstrip())
            else:
                status = _negative(r, n)
        return status
    if args.command == "dtc":
        r = client.get_dtc_by_status_mask(args.mask)
        if not r.positive:
            return _negative(r)
        names = {d["number"]: d["name"] for d in desc["dtc"]}
        for d in r.service_data.dtcs:
            s = d.status.get_byte_as_int()
            print(f"{d.id:06X} {names.get(d.id, '?'):18} status 0x{s:02X} {' '.join(status_names(s))}")
        if not r.service_data.dtcs:
            print("no DTC")
        return 0
    if args.command == "routine":
        return _routine(args, desc, client)
    if args.command == "clear":
        group = int(args.args[0], 16) if args.args else 0xFFFFFF
        r = client.clear_dtc(group)
        return 0 if r.positive else _negative(r)
    if args.command == "reset":
        kinds = {"hard": 0x01, "soft": 0x03}
        if args.args[:1] not in (["hard"], ["soft"]):
            print("dct-diag: reset hard|soft", file=sys.stderr)
            return 2
        r = client.ecu_reset(kinds[args.args[0]])
        return 0 if r.positive else _negative(r)
    # raw
    try:
        payload = bytes.fromhex("".join(args.args))
    except ValueError:
        print(f"dct-diag: not hex: {' '.join(args.args)!r}", file=sys.stderr)
        return 2
    if not payload:
        print("dct-diag: raw needs a request, e.g. raw 22F190", file=sys.stderr)
        return 2
    client.conn.send(payload)
    resp = client.conn.wait_frame(timeout=args.timeout, exception=True)
    print(resp.hex())
    return 1 if resp[:1] == b"\x7f" else 0


def _negative(r, what: str = "") -> int:
    print(f"negative response{' to ' + what if what else ''}: NRC 0x{r.code:02X} ({r.code_name})", file=sys.stderr)
    return 1


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    desc = diagnostics.load()
    if args.command == "list":
        return _list(desc)
    if args.kernel_isotp and args.interface != "socketcan":
        print("dct-diag: --kernel-isotp needs --interface socketcan", file=sys.stderr)
        return 2
    import udsoncan
    from udsoncan.client import Client
    from udsoncan.exceptions import TimeoutException

    from dct_tools import load_db

    level_desc = desc["security_level"][0]
    config = dict(udsoncan.configs.default_client_config)
    config.update({
        "exception_on_negative_response": False,
        "data_identifiers": {d["id"]: _codec(d) for d in desc["did"]},
        # udsoncan calls it with these keyword names.
        "security_algo": lambda level, seed, params: security_key(level_desc, seed),
        "request_timeout": args.timeout,
        "p2_timeout": args.timeout,
    })
    try:
        conn, bus = _connection(args, load_db())
    except Exception as exc:  # python-can and the kernel raise many kinds for a bad interface
        print(f"dct-diag: cannot open {args.interface} {args.channel or default_channel(args.interface)}: {exc}",
              file=sys.stderr)
        return 2
    try:
        with Client(conn, config=config) as client:
            return _run(args, desc, client)
    except TimeoutException:
        print(f"dct-diag: no response within {args.timeout} s", file=sys.stderr)
        return 3
    finally:
        if bus is not None:
            bus.shutdown()


if __name__ == "__main__":
    sys.exit(main())
