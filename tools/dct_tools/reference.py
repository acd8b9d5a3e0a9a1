"""A reference cyclic frame sent by the Linux kernel's broadcast manager, for timing benches.

    python -m dct_tools.reference --channel vcan0 [--period-ms 10] [--duration S] [--id 0x7F0]

python-can's ``send_periodic`` on a socketcan bus hands the frame to the kernel's
broadcast manager (CAN_BCM), which sends it from a kernel timer: no user process has
to wake up for it. Its periods, measured in the same candump log as the nodes', are what
the kernel itself achieves on that machine, the yardstick of tools/bench-periods (issue 15).

The frame carries 8 zero bytes (the nodes' frames are 8 bytes long too) and an ID the
CAN matrix does not use: the ID is checked against the DBC, so the reference can never
be mistaken for one of its messages. The nodes count it as an unknown frame, which is
why only the bench sends it, not the CI runs.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from typing import Sequence

from . import load_db_or_exit

DEFAULT_ID = 0x7F0  # not in the matrix (checked at start)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m dct_tools.reference", description=__doc__.split("\n\n")[0])
    p.add_argument("--channel", default="vcan0", help="SocketCAN interface (default vcan0)")
    p.add_argument("--period-ms", type=float, default=10.0, help="the frame's period [ms] (default 10)")
    p.add_argument("--duration", type=float, default=None, help="seconds to send, then exit (default: until SIGINT/SIGTERM)")
    p.add_argument("--id", type=lambda s: int(s, 0), default=DEFAULT_ID,
                   help=f"standard frame ID the DBC does not use (default 0x{DEFAULT_ID:X})")
    p.add_argument("--dbc", default=None, help="CAN matrix to check the ID against (default: $DCT_DBC or dbc/dct.dbc)")
    args = p.parse_args(argv)
    if not 0 <= args.id <= 0x7FF:
        p.error(f"--id 0x{args.id:X} is not a standard 11-bit ID")
    if not args.period_ms > 0:
        p.error("--period-ms must be positive")
    db = load_db_or_exit(args.dbc, "dct_tools.reference")
    used = {m.frame_id: m.name for m in db.messages}
    if args.id in used:
        p.error(f"--id 0x{args.id:X} is the DBC's {used[args.id]}: a reference must not look like a message of the matrix")

    import can

    try:
        bus = can.Bus(interface="socketcan", channel=args.channel)
    except (OSError, can.CanError) as exc:
        print(f"dct_tools.reference: cannot open {args.channel}: {exc}", file=sys.stderr)
        return 1
    stop = False

    def on_signal(_sig, _frame):
        nonlocal stop
        stop = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    msg = can.Message(arbitration_id=args.id, is_extended_id=False, data=bytes(8))
    task = bus.send_periodic(msg, args.period_ms / 1000.0)
    if isinstance(task, can.broadcastmanager.ThreadBasedCyclicSendTask):
        task.stop()
        bus.shutdown()
        print(f"dct_tools.reference: {args.channel}: python-can fell back to a thread, not the kernel's "
              "broadcast manager; that is no reference", file=sys.stderr)
        return 1
    print(f"dct_tools.reference: 0x{args.id:X} every {args.period_ms:g} ms on {args.channel} "
          f"by the kernel's broadcast manager ({type(task).__name__})", flush=True)
    end = None if args.duration is None else time.monotonic() + args.duration
    try:
        while not stop and (end is None or time.monotonic() < end):
            time.sleep(0.05)
    finally:
        task.stop()
        bus.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
