"""Record any python-can bus as a candump ``-l`` log: candump for buses the kernel
does not have (python-can's ``udp_multicast`` above all).

Why: on a machine without kernel CAN there is no candump, yet every check and
report here reads candump logs. Each frame is stamped with the wall clock when it
is received, as candump stamps it, and written as one ``(stamp) LABEL ID#DATA``
line (``dct_tools.candump.format_line``), flushed line by line so a log cut short
by a kill loses at most the line being written. SIGINT and SIGTERM stop it
cleanly; it then says how many frames it wrote.

    dct-record --interface udp_multicast --channel 239.74.163.2 --out bus.log
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from pathlib import Path
from types import FrameType

import can

from . import UDP_MULTICAST_GROUP, candump


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="dct-record",
        description="Record a python-can bus as a candump -l log (one line per frame, receive-time stamps).",
    )
    p.add_argument("--interface", default="udp_multicast",
                   help="python-can interface (default: %(default)s)")
    p.add_argument("--channel", default=UDP_MULTICAST_GROUP,
                   help="python-can channel; for udp_multicast the group (default: %(default)s, python-can's IPv4 group)")
    p.add_argument("--out", required=True, type=Path, help="log file to write (overwritten)")
    p.add_argument("--label", default=None,
                   help="the channel name written in each line (default: the interface name; no spaces)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S seconds (default: until SIGINT or SIGTERM)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    label = args.label or args.interface
    if not label or any(c.isspace() for c in label):
        print(f"dct-record: --label must be one word, got {label!r}", file=sys.stderr)
        return 2
    if args.duration is not None and args.duration <= 0:
        print("dct-record: --duration must be positive", file=sys.stderr)
        return 2
    stop = False

    def _stop(_sig: int, _frame: FrameType | None) -> None:
        nonlocal stop
        stop = True

    if threading.current_thread() is threading.main_thread():  # (tests call main from a thread)
        signal.signal(signal.SIGINT, _stop)
        signal.signal(signal.SIGTERM, _stop)
    try:
        bus = can.Bus(interface=args.interface, channel=args.channel)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        print(f"dct-record: cannot open {args.interface} {args.channel}: {exc}", file=sys.stderr)
        return 1
    count = 0
    end = None if args.duration is None else time.monotonic() + args.duration
    try:
        with open(args.out, "w", encoding="utf-8", buffering=1) as fh:
            while not stop and (end is None or time.monotonic() < end):
                msg = bus.recv(timeout=0.1)
                if msg is None or msg.is_error_frame or msg.is_remote_frame:
                    continue
                stamp = time.time()
                frame = candump.Frame(stamp, label, msg.arbitration_id, msg.is_extended_id,
                                      bytes(msg.data), msg.is_fd)
                fh.write(candump.format_line(frame) + "\n")
                count += 1
    except OSError as exc:
        print(f"dct-record: {args.out}: {exc}", file=sys.stderr)
        return 1
    finally:
        bus.shutdown()
    print(f"dct-record: {count} frames from {args.interface} {args.channel} in {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
