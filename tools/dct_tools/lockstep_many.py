"""Many lockstep runs over a real bus from one Python process.

``tests/lockstep_vcan.sh`` starts ``dct-replay --clock lockstep`` once per run.  Under
the VM's emulated CPU a Python start that imports python-can and cantools and reads
the DBC costs seconds, more than a short scenario's whole lockstep run; this module
pays it once for a list of scenarios.  Per scenario and run k it does what the shell
script does: fresh ``plant`` and ``tcu`` with ``--clock lockstep``, waits until both
say "lockstep time", runs ``lockstep.run`` as ``dct-replay --clock lockstep`` does,
stops the nodes and writes OUT/<name>.<k>.log (and the nodes' stderr beside it).
The expectations are not evaluated here (the caller reads the logs).

    python -m dct_tools.lockstep_many OUT RUNS SCENARIO... [--bin DIR] [--channel vcan0]
    python -m dct_tools.lockstep_many OUT RUNS SCENARIO... --interface udp_multicast --channel 239.74.163.2

On python-can's udp_multicast bus the nodes get ``--iface udp_multicast:CHANNEL``
(run it in a network namespace with loopback only, as tests/test_lockstep_udp.py
does: multicast follows the routing table, and here the default route leaves the
machine).

Prints one line per run; exit status 1 when a run failed (a node did not start or
did not acknowledge), 2 for bad usage or a bad scenario file.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Sequence

from . import candump, default_channel, die_with_parent, load_db_or_exit, lockstep
from .drive import open_bus
from .replay import final_values
from .scenario import ScenarioError, load

PROG = "lockstep_many"
READY = "lockstep time"  # what both nodes log once they listen for SIM_Step
START_TIMEOUT = 30.0  # s of the guest's clock; an exec under the VM's TCG takes up to 0.3 s


def node_iface(interface: str, channel: str) -> str:
    """The nodes' --iface for python-can's (interface, channel)."""
    return f"udp_multicast:{channel}" if interface == "udp_multicast" else channel


def _start(binary: Path, iface: str, err: Path) -> subprocess.Popen:
    env = dict(os.environ, RUST_LOG=os.environ.get("RUST_LOG", "info"))
    with open(err, "w", encoding="utf-8") as fh:
        return subprocess.Popen([str(binary), "--iface", iface, "--clock", "lockstep"], stderr=fh,
                                stdout=subprocess.DEVNULL, stdin=subprocess.DEVNULL, env=env,
                                preexec_fn=die_with_parent)


def _ready(logs: Sequence[Path], procs: Sequence[subprocess.Popen]) -> str | None:
    """None once every node logged READY; else why not (after START_TIMEOUT or an exit)."""
    deadline = time.monotonic() + START_TIMEOUT
    while True:
        if all(READY in p.read_text(encoding="utf-8", errors="replace") for p in logs):
            return None
        dead = [str(p.args[0]) for p in procs if p.poll() is not None]
        if dead:
            return f"exited before it was ready: {' '.join(dead)}"
        if time.monotonic() > deadline:
            return f"not ready within {START_TIMEOUT:g} s"
        time.sleep(0.02)


def _stop(procs: Sequence[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def run_one(db, sc, path: Path, k: int, out: Path, bindir: Path, channel: str,
            interface: str = "socketcan", batch: int = lockstep.BATCH) -> tuple[str | None, str]:
    """One lockstep run with fresh nodes: (None when it ran to the end, else what failed;
    what the recorder saw of the bus's reordering)."""
    import can

    name = path.stem
    logs = [out / f"{name}.{k}.{node}.log" for node in ("plant", "tcu")]
    iface = node_iface(interface, channel)
    procs = [_start(bindir / node, iface, log) for node, log in zip(("plant", "tcu"), logs)]
    try:
        why = _ready(logs, procs)
        if why is not None:
            return f"nodes: {why}", ""
        bus = open_bus(PROG, interface, channel)
        if bus is None:
            return f"cannot open {channel}", ""
        try:
            frames, stats, _wall = lockstep.run(db, bus, channel, sc.duration, sc.signals,
                                                lambda t: final_values(sc, t), batch=batch)
        except (lockstep.LockstepError, can.CanError, OSError) as exc:
            return str(exc), ""
        finally:
            bus.shutdown()
    finally:
        _stop(procs)
    candump.write_log(out / f"{name}.{k}.log", frames)
    seen = f"; {stats.reordered} frames arrived after their sender's acknowledgement"
    if stats.uncounted:
        seen += f", {stats.uncounted} uncounted"
    return (None if frames else "no frames"), seen


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog=f"python -m dct_tools.{PROG}", description=__doc__.split("\n\n")[0])
    p.add_argument("out", help="directory for <name>.<k>.log and the nodes' logs")
    p.add_argument("runs", type=int, help="runs per scenario, each with fresh nodes")
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO")
    p.add_argument("--bin", default=None, help="directory of plant and tcu (default: $DCT_BIN, else target/release)")
    p.add_argument("--interface", choices=("socketcan", "udp_multicast"), default="socketcan",
                   help="python-can interface of the bus (default: socketcan)")
    p.add_argument("--channel", default=None,
                   help="SocketCAN interface (default vcan0) or udp_multicast group (default 239.74.163.2, "
                        "python-can's IPv4 group)")
    p.add_argument("--batch", type=int, default=lockstep.BATCH, metavar="STEPS",
                   help="steps sent at once (dct-replay --batch; default: %(default)s)")
    args = p.parse_args(argv)
    channel = args.channel or default_channel(args.interface)
    if args.batch < 1:
        print(f"{PROG}: --batch must be at least 1 step, got {args.batch}", file=sys.stderr)
        return 2
    if args.runs < 1:
        print(f"{PROG}: RUNS must be >= 1, got {args.runs}", file=sys.stderr)
        return 2
    repo = Path(__file__).resolve().parents[2]
    bindir = Path(args.bin or os.environ.get("DCT_BIN") or repo / "target" / "release")
    db = load_db_or_exit(None, PROG)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        scenarios = [(Path(s), load(s, db)) for s in args.scenarios]
    except ScenarioError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    status = 0
    for path, sc in scenarios:
        for k in range(1, args.runs + 1):
            t0 = time.monotonic()
            why, seen = run_one(db, sc, path, k, out, bindir, channel, args.interface, args.batch)
            # the guest's clock: what the run cost in the VM, starts included
            print(f"lockstep: {path.stem} run {k}: {'ok' if why is None else 'FAILED: ' + why} "
                  f"({sc.duration:g} s virtual in {time.monotonic() - t0:.2f} s{seen})", flush=True)
            status = status if why is None else 1
    return status


if __name__ == "__main__":
    sys.exit(main())
