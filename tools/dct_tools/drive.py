"""DRIVER node: replays a simple driver (selector, pedals, paddles) onto the CAN bus.

Why a deadline loop and not python-can's ``send_periodic``: on socketcan that
uses the kernel broadcast manager, whose period drifts about 4 % long in our
VM, which the TCU's timeout monitoring and the period checks would flag.  We
sleep to absolute ``time.monotonic()`` deadlines instead, so lateness never
accumulates, and report how late we woke.  ``deadline_loop`` and
``E2ESender`` are shared with dct-replay (``replay.py``, which also measured
the BCM alternative).

Timeline (t = 0 at the first frame):
  * t < selector-delay: selector P, throttle 0 (the TCU needs to see P first).
  * from selector-delay: the chosen selector.
  * from selector-delay + throttle-delay: the chosen throttle.
  * brake: the chosen brake the whole run.
  * paddles: each ``--paddle up@T`` holds ShiftRequest=Up for --paddle-hold s.
On the end of --duration, SIGINT or SIGTERM a final frame with throttle 0 is sent.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Sequence

from . import dbc_path, default_channel, e2e, load_db_or_exit
from .scenario import request_follows

MESSAGE = "DRV_Inputs"
SELECTORS = ("P", "R", "N", "D", "M")


@dataclass(frozen=True)
class Paddle:
    request: str  # "Up" or "Down" (DBC choice names)
    at: float


@dataclass(frozen=True)
class Plan:
    """What the driver does, as a pure function of time (testable without a bus)."""

    selector: str = "D"
    throttle: float = 25.0
    brake: float = 0.0
    selector_delay: float = 0.5
    throttle_delay: float = 0.5
    paddles: tuple[Paddle, ...] = ()
    paddle_hold: float = 0.1
    grade: float = 0.0  # road grade, % (DRV_RoadGrade)

    def signals(self, t: float) -> dict[str, Any]:
        moved = t >= self.selector_delay
        throttle_on = t >= self.selector_delay + self.throttle_delay
        request = "None"
        for p in self.paddles:
            if p.at <= t < p.at + self.paddle_hold:
                request = p.request
        return {
            "DRV_Selector": self.selector if moved else "P",
            "DRV_ThrottlePedal": self.throttle if throttle_on else 0.0,
            "DRV_BrakePedal": self.brake,
            "DRV_ShiftRequest": request,
            "DRV_RoadGrade": self.grade,
        }


def _paddle(text: str) -> Paddle:
    direction, sep, at = text.partition("@")
    names = {"up": "Up", "down": "Down"}
    if not sep or direction.lower() not in names:
        raise argparse.ArgumentTypeError(f"expected up@SECONDS or down@SECONDS, got {text!r}")
    try:
        t = float(at)
    except ValueError:
        raise argparse.ArgumentTypeError(f"bad time in {text!r}") from None
    if not math.isfinite(t) or t < 0:
        raise argparse.ArgumentTypeError(f"time in {text!r} is not a number of seconds from the start, 0 or more")
    return Paddle(names[direction.lower()], t)


def _grade(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a grade in %, got {text!r}") from None
    if not -25.6 <= v <= 25.4:  # DRV_RoadGrade's range in the DBC
        raise argparse.ArgumentTypeError(f"grade {v} % outside -25.6..25.4 %")
    return v


def _percent(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0.0 <= value <= 100.0:
        raise argparse.ArgumentTypeError(f"{value} outside 0..100 %")
    return value


def _paddle_hold(text: str) -> float:
    value = _nonneg(text)
    # The TCU acts on a request two DRV_Inputs frames in a row carry (DBC DRV_ShiftRequest).
    if value < 0.02:
        raise argparse.ArgumentTypeError(f"{value} s is less than two 10 ms cycles: the TCU acts on a request "
                                         f"two frames carry")
    return value


def paddle_spacing_error(paddles: Sequence[Paddle], hold: float, period: float) -> str | None:
    """Why two of `paddles`, each held `hold` s, would not be two requests, or None: the
    scenario files' rule (`scenario.request_follows`). Closer, the requests merge into one
    or the second is missed."""
    ordered = sorted(paddles, key=lambda q: q.at)
    for prev, nxt in zip(ordered, ordered[1:]):
        released = prev.at + hold
        if not request_follows(prev.at, hold, nxt.at, period):
            return (f"--paddle {nxt.request.lower()}@{nxt.at:g} starts less than two cycles "
                    f"({2.0 * period * 1e3:g} ms) after --paddle {prev.request.lower()}@{prev.at:g} is released "
                    f"at {released:g} s (--paddle-hold {hold:g}): the TCU needs two frames of None between "
                    f"two requests")
    return None


def _nonneg(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{value} is negative")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="dct-drive",
        description=f"Send {MESSAGE} (E2E protected, at its DBC cycle time) as the DRIVER node.",
        epilog="Exit status: 0 ok, 1 send errors occurred, 2 bad arguments or the bus could not be opened.",
    )
    p.add_argument("--interface", default="socketcan", help="python-can interface (default: %(default)s; 'virtual' for a dry run)")
    p.add_argument("--channel", default=None,
                   help="python-can channel (default: vcan0; for udp_multicast 239.74.163.2, python-can's IPv4 group)")
    p.add_argument("--dbc", default=None, help=f"CAN matrix (default: $DCT_DBC, else {dbc_path(None)})")
    p.add_argument("--selector", choices=SELECTORS, default="D", help="selector position after --selector-delay (default: %(default)s)")
    p.add_argument("--throttle", type=_percent, default=25.0, metavar="PCT", help="accelerator pedal %% once it starts (default: %(default)s)")
    p.add_argument("--brake", type=_percent, default=0.0, metavar="PCT", help="brake pedal %%, held the whole run (default: %(default)s)")
    p.add_argument("--grade", type=_grade, default=0.0, metavar="PCT",
                   help="road grade in %% (rise over run, positive uphill), held the whole run (default: %(default)s)")
    p.add_argument("--duration", type=_nonneg, default=8.0, metavar="S", help="seconds to run before stopping (default: %(default)s)")
    p.add_argument("--selector-delay", type=_nonneg, default=0.5, metavar="S", help="seconds in P before moving to --selector (default: %(default)s)")
    p.add_argument(
        "--throttle-delay", type=_nonneg, default=0.5, metavar="S",
        help="seconds after the selector move before the throttle is applied (default: %(default)s)",
    )
    p.add_argument(
        "--paddle", type=_paddle, action="append", default=[], metavar="up@S|down@S",
        help="paddle request at S seconds from start (repeatable, each starting at least --paddle-hold plus "
             "two cycles, 0.02 s, after the one before; the TCU honours it in M only)",
    )
    p.add_argument("--paddle-hold", type=_paddle_hold, default=0.1, metavar="S",
                   help="how long each paddle request is held, at least two cycles, 0.02 s (default: %(default)s)")
    p.add_argument(
        "--late-ms", type=float, default=2.0, metavar="MS",
        help="a frame sent more than this after its deadline counts as late (default: %(default)s)",
    )
    p.add_argument(
        "--e2e", choices=sorted(SENDERS), default="own",
        help="whose AUTOSAR E2E profile 1 protects the frames: this package's (own) or the third-party "
             "autosar-e2e package's e2e_p01_protect (default: %(default)s)",
    )
    p.add_argument("-v", "--verbose", action="store_true", help="print every state change of the driver inputs")
    return p


@dataclass
class Stats:
    sent: int = 0
    late: int = 0
    skipped: int = 0  # deadlines dropped because we woke more than a period late
    send_errors: int = 0
    max_late: float = 0.0
    last_error: str = ""
    #: lockstep only: received frames that arrived after their sender's acknowledgement of
    #: their step (the bus reordered one sender's frames; the count in the acknowledgement
    #: still tagged them right)
    reordered: int = 0
    #: lockstep only: received frames no acknowledgement counted (another sender on the bus)
    uncounted: int = 0

    def summary(self, period: float) -> str:
        return (
            f"dct-drive: {self.sent} frames sent, {self.late} late deadlines, "
            f"max lateness {self.max_late * 1e3:.2f} ms, {self.skipped} skipped, "
            f"{self.send_errors} send errors (period {period * 1e3:.0f} ms)"
            + (f"; last error: {self.last_error}" if self.last_error else "")
        )


class _Stop:
    """Set by SIGINT/SIGTERM; the loop polls it, so the final frame is always sent."""

    def __init__(self) -> None:
        self.requested = False
        self.signame = ""

    def __call__(self, signum: int, _frame: object) -> None:
        self.requested = True
        self.signame = signal.Signals(signum).name


def signal_defaults(msg: Any) -> dict[str, Any]:
    """Every signal of ``msg`` at its DBC start value (else 0, clipped to its range).

    Why: cantools' strict encoding needs every signal, and a sender should not
    break when the DBC gains one (DRV_RoadGrade was added after dct-drive).
    GenSigStartValue is raw (Vector's convention, cantools' ``raw_initial``);
    cantools' scaled ``initial`` is a choice name for a signal with a value table,
    so the number is scaled here without the table.
    """
    out: dict[str, Any] = {}
    for sig in msg.signals:
        value = 0 if sig.raw_initial is None else sig.conversion.raw_to_scaled(sig.raw_initial, decode_choices=False)
        if sig.minimum is not None:
            value = max(value, sig.minimum)
        if sig.maximum is not None:
            value = min(value, sig.maximum)
        out[sig.name] = value
    return out


class E2ESender:
    """Encodes and sends one E2E-protected message, owning its alive counter.

    Signals not given to ``send`` take their DBC defaults (``signal_defaults``).
    Send errors are counted in ``stats``, never raised: one lost frame must not
    end a drive.
    """

    def __init__(self, bus: Any, db: Any, stats: Stats, message: str = MESSAGE) -> None:
        self.bus, self.db, self.stats, self.message = bus, db, stats, message
        self.msg = db.get_message_by_name(message)
        self.defaults = signal_defaults(self.msg)
        self.counter = 0
        import can  # local: lets the plan be tested without python-can

        self._can = can

    def encode(self, values: dict[str, Any], counter: int) -> bytes:
        return e2e.encode_protected(self.db, self.message, {**self.defaults, **values}, counter)

    def send(self, values: dict[str, Any]) -> None:
        can = self._can
        data = self.encode(values, self.counter)
        self.counter = e2e.next_counter(self.counter)
        try:
            self.bus.send(can.Message(arbitration_id=self.msg.frame_id, is_extended_id=self.msg.is_extended_frame, data=data))
            self.stats.sent += 1
        except (can.CanError, OSError) as exc:
            self.stats.send_errors += 1
            self.stats.last_error = str(exc)
            return
        self.sent(data)

    def sent(self, data: bytes) -> None:
        """Called with each frame's payload once the bus took it (a hook: nothing here)."""


class AutosarE2ESender(E2ESender):
    """As E2ESender, but the alive counter and the CRC are the third-party autosar-e2e
    package's (``e2e_p01_protect``, DataIDMode BOTH, counter incremented by it): a driver
    protected by someone else's profile 1, for interoperability runs (``--e2e autosar-e2e``).
    cantools places the signals; this module computes nothing of the protection."""

    def __init__(self, bus: Any, db: Any, stats: Stats, message: str = MESSAGE) -> None:
        super().__init__(bus, db, stats, message)
        from e2e.p01 import E2E_P01_DATAID_BOTH, e2e_p01_protect

        self._protect, self._mode = e2e_p01_protect, E2E_P01_DATAID_BOTH
        did = e2e.data_id(self.msg)
        if did is None:
            raise ValueError(f"{message} has no E2E_DataID attribute")
        self.data_id = did
        self._last: bytearray | None = None

    def encode(self, values: dict[str, Any], counter: int) -> bytes:
        crc_name, ctr_name = e2e.signal_names(self.msg)
        # The counter field holds the last frame's counter; e2e_p01_protect increments it
        # (14 wraps to 0). The first frame starts from 14, so it carries 0.
        prev = e2e.alive_counter(self.db, self.message, bytes(self._last)) if self._last else e2e.COUNTER_MAX
        data = bytearray(self.msg.encode({**self.defaults, **values, crc_name: 0, ctr_name: prev},
                                         scaling=True, strict=True))
        self._protect(data, self.data_id, data_id_mode=self._mode, increment_counter=True)
        self._last = data
        return bytes(data)


SENDERS = {"own": E2ESender, "autosar-e2e": AutosarE2ESender}


def deadline_loop(period: float, duration: float, tick: Callable[[float], None], stats: Stats, late_s: float,
                  stop: _Stop, clock: Callable[[], float] = time.monotonic,
                  sleep: Callable[[float], None] = time.sleep) -> float:
    """Call ``tick(t)`` at the absolute deadlines t = k * period for t < ``duration``.

    Sleeps to ``t0 + k * period`` so lateness never accumulates; a wake-up more
    than a period late drops the missed slots (counted in ``stats.skipped``)
    instead of bursting.  ``t`` is the scheduled time from the first slot.
    Returns ``t0`` (the clock at the first slot) so callers can relate times.
    """
    t0 = clock()
    k = 0
    while not stop.requested:
        deadline = t0 + k * period
        if deadline - t0 >= duration:
            break
        now = clock()
        if deadline > now:
            sleep(deadline - now)
            now = clock()
        lateness = now - deadline
        if lateness > period:
            # Woke more than a whole period late: drop the missed slots rather
            # than sending a burst that would break the minimum frame spacing.
            missed = int(lateness // period)
            stats.skipped += missed
            k += missed
            deadline = t0 + k * period
            lateness = now - deadline
        if lateness > late_s:
            stats.late += 1
        stats.max_late = max(stats.max_late, lateness)
        tick(deadline - t0)
        k += 1
    return t0


def run(bus: Any, db: Any, plan: Plan, duration: float, late_s: float, verbose: bool = False,
        stop: _Stop | None = None, clock=time.monotonic, sleep=time.sleep, protect: str = "own") -> Stats:
    """Send DRV_Inputs until ``duration`` or ``stop``; returns the timing statistics.
    ``protect``: whose E2E profile 1 protects the frames (a key of SENDERS)."""
    period = db.get_message_by_name(MESSAGE).cycle_time / 1000.0
    stop = stop or _Stop()
    stats = Stats()
    sender = SENDERS[protect](bus, db, stats)
    last_state: list[dict[str, Any] | None] = [None]

    def tick(t: float) -> None:
        values = plan.signals(t)
        if verbose and values != last_state[0]:
            print(f"t={t:7.3f}s {values}", flush=True)
        last_state[0] = values
        sender.send(values)

    t0 = deadline_loop(period, duration, tick, stats, late_s, stop, clock, sleep)
    final = plan.signals(clock() - t0)
    final["DRV_ThrottlePedal"] = 0.0
    final["DRV_ShiftRequest"] = "None"
    sender.send(final)
    return stats


def open_bus(prog: str, interface: str, channel: str) -> Any:
    """A python-can bus, or None after a one-line error naming the interface."""
    import can

    try:
        return can.Bus(interface=interface, channel=channel)
    except (can.CanError, OSError, ValueError, ImportError, NotImplementedError) as exc:
        print(f"{prog}: cannot open {interface} channel {channel}: {exc}", file=sys.stderr)
        return None


@contextmanager
def stop_on_signals() -> Iterator[_Stop]:
    """A _Stop that SIGINT and SIGTERM set while the block runs (old handlers back after)."""
    stop = _Stop()
    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.e2e == "autosar-e2e":
        try:
            import e2e.p01  # noqa: F401
        except ImportError:
            print("dct-drive: --e2e autosar-e2e needs the autosar-e2e package: pip install autosar-e2e", file=sys.stderr)
            return 2
    db = load_db_or_exit(args.dbc, "dct-drive")
    spacing = paddle_spacing_error(args.paddle, args.paddle_hold, db.get_message_by_name(MESSAGE).cycle_time / 1000.0)
    if spacing is not None:
        parser.error(spacing)
    plan = Plan(args.selector, args.throttle, args.brake, args.selector_delay, args.throttle_delay,
                tuple(args.paddle), args.paddle_hold, args.grade)
    channel = args.channel or default_channel(args.interface)
    bus = open_bus("dct-drive", args.interface, channel)
    if bus is None:
        return 2
    try:
        with stop_on_signals() as stop:
            stats = run(bus, db, plan, args.duration, args.late_ms / 1000.0, args.verbose, stop, protect=args.e2e)
    finally:
        bus.shutdown()
    period = db.get_message_by_name(MESSAGE).cycle_time / 1000.0
    print(stats.summary(period) + f"; E2E protection: {args.e2e}" + (f" (stopped by {stop.signame})" if stop.signame else ""))
    return 1 if stats.send_errors else 0


if __name__ == "__main__":
    sys.exit(main())
