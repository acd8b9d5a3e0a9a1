"""Lockstep time over a real bus: dct-replay as the clock of `tcu` and `plant`.

With ``--clock lockstep`` the nodes never look at the wall clock: time is the
step number times the step size, and it advances only when the driver says so,
with the DBC's SIM_Step frame.  One step n (virtual time t = n * step):

  1. ``SIM_Step(n, Tcu)``, with the number of frames we sent in step n - 1;
  2. the TCU hands itself every frame tagged with an earlier step, runs its
     timers up to t, sends its frames and ``SIM_TcuAck(n)`` with their number;
  3. on that acknowledgement the plant does the same and sends ``SIM_PlantAck(n)``
     (the plant's turn needs no round trip through Python);
  4. once we hold both acknowledgements and every frame they count, we send our
     DRV_Inputs of t (at its DBC cycle time), which ends the step.

A frame is tagged with the step its sender sent it in, by that sender's own
closing frames (see Tagger), which count the step's frames: on vcan a frame can
overtake an earlier one of the same sender (frames are queued per CPU), so no
arrival order is trusted.  A node waits for every other sender's frames of step
n - 1 before its turn n (the TCU: SIM_Step n and SIM_PlantAck n - 1; the plant:
SIM_TcuAck n, every TCU frame of step n, and SIM_Step n, in either order), and
computes step n from what was sent up to step n - 1 (the order of the in-process
lockstep of dct-sim).  Only one node sends at a time, and nobody sends a frame of
step n + 1 before every receiver holds all of step n: the frames and their bytes
are the same on every run, and the recording puts each step's frames in a
canonical order (Tagger.take), with virtual timestamps (t of the step).  Nothing
waits for the wall clock: the run takes as long as the nodes and this script need
per step.
"""

from __future__ import annotations

import contextlib
import os
import time
from typing import IO, Any, Callable, Iterator

from . import candump
from .drive import MESSAGE, E2ESender, Stats, _Stop

STEP = "SIM_Step"
END_ACK = ("SIM_PlantAck", "SIM_PlantAckStep")
TCU_ACK = ("SIM_TcuAck", "SIM_TcuAckStep")
#: The canonical order of a step's frames: by sender, each one's acknowledgement last.
SENDERS = ("DRIVER", "TCU", "PLANT")


class Tagger:
    """Tags received frames with the step their sender sent them in, as the nodes do
    (dct-io's lockstep ``Tags``), and gives a step's frames in a canonical order.

    The bus gives no order across senders, and on vcan not even one sender's (frames
    are queued per CPU; a sender moved to another CPU between two sends can see the
    second overtake the first).  So a frame is tagged by its sender's closing frames,
    which count the frames of their step: a TCU or plant frame that arrives while its
    sender's last acknowledgement still counts frames not received belongs to that
    step, any other to the next (last acknowledgement + 1); any other frame (driver
    side, unknown IDs) to the current step.  A step's frames are logged SIM_Step and
    our own frames first (as sent), then the other driver-side frames, the TCU's and
    SIM_TcuAck, the plant's and SIM_PlantAck, each sender's in arrival order."""

    def __init__(self, db: Any) -> None:
        # The TCU and the plant are nodes with turns; any other sender (the driver, a
        # diagnostic tester) is on the driver's side.
        self.sender = {m.frame_id: m.senders[0] if m.senders[0] in ("TCU", "PLANT") else "DRIVER"
                       for m in db.messages if m.senders and not m.is_extended_frame}
        self.ack_ids = {db.get_message_by_name(TCU_ACK[0]).frame_id: "TCU",
                        db.get_message_by_name(END_ACK[0]).frame_id: "PLANT"}
        self.last_ack = {"TCU": -1, "PLANT": -1}
        #: frames received since the sender's last acknowledgement, and those it counted still to come
        self.open = {"TCU": 0, "PLANT": 0}
        self.owed = {"TCU": 0, "PLANT": 0}
        #: frames that arrived after their sender's acknowledgement of their step (reordered by the bus)
        self.late = 0
        #: frames no acknowledgement counted (another process sending as the TCU or the plant)
        self.uncounted = 0
        self.step = 0
        # sender -> [(step, (id, extended, data))] in arrival order; acknowledgements apart
        self.pending: dict[str, list[tuple[int, tuple[int, bool, bytes]]]] = {s: [] for s in SENDERS}
        self.acks: dict[str, list[tuple[int, tuple[int, bool, bytes]]]] = {s: [] for s in SENDERS}

    def receive(self, can_id: int, ext: bool, data: bytes) -> bool:
        """Tags a received frame; True for an acknowledgement (of any step)."""
        frame = (can_id, ext, data)
        who = None if ext else self.ack_ids.get(can_id)
        if who is not None and len(data) >= 4:
            # SIM_*AckStep: bits 0..31, SIM_*AckFrames: bits 32..47, little endian
            n = int.from_bytes(data[:4], "little")
            counted = int.from_bytes(data[4:6], "little")
            self.last_ack[who] = n
            self.acks[who].append((n, frame))
            self.owed[who] = max(0, counted - self.open[who])
            self.uncounted += max(0, self.open[who] - counted)
            self.open[who] = 0
            return True
        who = "DRIVER" if ext else self.sender.get(can_id, "DRIVER")
        if who == "DRIVER":
            tag = self.step
        elif self.owed[who] > 0:
            self.owed[who] -= 1
            self.late += 1
            tag = self.last_ack[who]
        else:
            self.open[who] += 1
            tag = self.last_ack[who] + 1
        self.pending[who].append((tag, frame))
        return False

    def complete(self) -> bool:
        """True when every frame the last acknowledgements counted has arrived."""
        return not any(self.owed.values())

    def take(self, n: int) -> list[tuple[int, bool, bytes]]:
        """The received frames of steps up to n, in the canonical order."""
        out: list[tuple[int, bool, bytes]] = []
        for who in SENDERS:
            for queue in (self.pending[who], self.acks[who]):
                out.extend(f for k, f in queue if k <= n)
                queue[:] = [(k, f) for k, f in queue if k > n]
        return out


@contextlib.contextmanager
def _one_cpu(bus: Any) -> Iterator[None]:
    """On a SocketCAN bus, runs on the first CPU this process may use, as the nodes do
    with --clock lockstep (dct-io's ``pin_to_one_cpu``): vcan queues a frame on the
    sending CPU, so a sender moved to another CPU between SIM_Step and its DRV_Inputs
    could see the second overtake the first.  The old mask is restored afterwards
    (child processes started later inherit it)."""
    if getattr(bus, "socket", None) is None or not hasattr(os, "sched_setaffinity"):
        yield
        return
    old = os.sched_getaffinity(0)
    try:
        os.sched_setaffinity(0, {min(old)})
    except OSError:
        old = set()  # cannot pin: the count in SIM_Step still tags every frame right
    try:
        yield
    finally:
        if old:
            os.sched_setaffinity(0, old)


class LockstepError(Exception):
    """A node did not acknowledge a step (not running, or not with --clock lockstep)."""


class _Logged(E2ESender):
    """E2ESender that also appends what it sent to the recording."""

    def __init__(self, bus: Any, db: Any, stats: Stats, frames: list[candump.Frame], channel: str) -> None:
        super().__init__(bus, db, stats)
        self.frames, self.channel, self.t = frames, channel, 0.0
        self._cache: dict[Any, bytes] = {}

    def encode(self, values: dict[str, Any], counter: int) -> bytes:
        # Inputs hold still for many steps and the counter cycles through 15 values:
        # the encodings repeat (cantools and the CRC cost most of a step in the VM).
        key = (tuple(sorted(values.items())), counter)
        data = self._cache.get(key)
        if data is None:
            if len(self._cache) > 4096:
                self._cache.clear()
            data = self._cache[key] = super().encode(values, counter)
        return data

    def sent(self, data: bytes) -> None:
        self.frames.append(candump.Frame(self.t, self.channel, self.msg.frame_id, self.msg.is_extended_frame, data))


def _receiver(bus: Any) -> Callable[[float], tuple[int, bool, bytes] | None]:
    """recv(timeout) -> (id, extended, data) of the next data frame, or None on timeout.

    On socketcan it reads the bus's socket with python-can's own frame decoding
    (``dissect_can_frame``) and skips the Message object, the timestamp's ancillary
    data and the filter loop of ``Bus.recv``: a step receives a dozen frames, and in
    the emulated VM that bookkeeping was a third of a step's time."""
    import select

    sock = getattr(bus, "socket", None)
    try:
        from can.interfaces.socketcan import constants as k
        from can.interfaces.socketcan.socketcan import dissect_can_frame
    except ImportError:
        sock = None
    if sock is None:
        def slow(timeout: float) -> tuple[int, bool, bytes] | None:
            msg = bus.recv(timeout=timeout)
            if msg is None:
                return None
            if msg.is_error_frame or msg.is_remote_frame:
                return (-1, False, b"")
            return (msg.arbitration_id, msg.is_extended_id, bytes(msg.data))
        return slow

    def fast(timeout: float) -> tuple[int, bool, bytes] | None:
        ready, _, _ = select.select([sock], [], [], timeout)
        if not ready:
            return None
        can_id, length, _flags, data = dissect_can_frame(sock.recv(72))
        if can_id & (k.CAN_ERR_FLAG | k.CAN_RTR_FLAG):
            return (-1, False, b"")
        ext = bool(can_id & k.CAN_EFF_FLAG)
        # linux/can.h: CAN_EFF_MASK 0x1FFFFFFF, CAN_SFF_MASK 0x7FF
        return (can_id & (0x1FFFFFFF if ext else 0x7FF), ext, bytes(data[:length]))
    return fast


def _missing(n: int, t: float, acked: set[int], tcu_ack_id: int, tagger: Tagger, timeout: float,
             channel: str) -> str:
    """Why step n did not end within the timeout, for LockstepError."""
    if len(acked) == 2:
        owed = ", ".join(f"{k} of the {who}'s" for who, k in tagger.owed.items() if k)
        return (f"step {n} (t = {t:.3f} s): both acknowledgements arrived, but not {owed} frames they "
                f"count, within {timeout:g} s: a frame was lost on {channel} (receive buffer overrun?)")
    tcu_done = tcu_ack_id in acked
    who = "plant" if tcu_done else "tcu"
    return (f"no {'SIM_PlantAck' if tcu_done else 'SIM_TcuAck'} for step {n} (t = {t:.3f} s) within "
            f"{timeout:g} s: is the {who} running with --clock lockstep on {channel}?")


def run(db: Any, bus: Any, channel: str, duration: float, signals: Callable[[float], dict[str, Any]],
        final: Callable[[float], dict[str, Any]], step_s: float = 0.01, stop: _Stop | None = None,
        ack_timeout: float = 5.0, progress: IO[str] | None = None) -> tuple[list[candump.Frame], Stats, float]:
    """Step the bus from t = 0 to ``duration``; returns (recording, sender stats, wall seconds).

    ``signals(t)`` are the DRV_Inputs values at t; the last DRV_Inputs frame carries
    ``final(t)`` (foot off), as the real-time replay ends.  Raises LockstepError when a
    node does not acknowledge within ``ack_timeout`` s (wall clock)."""
    if type(bus).__name__ == "UdpMulticastBus":
        bus = _WithoutEcho(bus)
    with _one_cpu(bus):
        return _run(db, bus, channel, duration, signals, final, step_s, stop, ack_timeout, progress)


class _WithoutEcho:
    """A python-can bus that does not hear its own frames, for python-can's udp_multicast.

    That bus sends and receives on one socket, and the kernel loops its multicast
    datagrams back to it (python-can says own messages are unsupported, yet they
    arrive), where a SocketCAN bus does not hear itself.  The datagrams carry nothing
    that tells our own apart from another sender's, so each frame sent is owed once:
    the first received frame with the same ID and bytes pays it and is dropped.  Over
    loopback a datagram comes back after every one sent before it; a frame another
    sender sent with the same ID and bytes would be taken for the echo only in a race
    with ours, and in lockstep only the driver sends its IDs."""

    def __init__(self, bus: Any) -> None:
        self._bus = bus
        self._owed: dict[tuple[int, bytes], int] = {}

    def send(self, msg: Any, timeout: float | None = None) -> None:
        key = (msg.arbitration_id, bytes(msg.data))
        self._bus.send(msg, timeout)
        self._owed[key] = self._owed.get(key, 0) + 1

    def recv(self, timeout: float | None = None) -> Any:
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            msg = self._bus.recv(timeout=left)
            if msg is None:
                return None
            key = (msg.arbitration_id, bytes(msg.data))
            n = self._owed.get(key, 0)
            if n == 0:
                return msg
            if n == 1:
                del self._owed[key]
            else:
                self._owed[key] = n - 1
            # past the deadline the next recv only polls: what is queued still comes out

    def __getattr__(self, name: str) -> Any:
        return getattr(self._bus, name)


def _run(db: Any, bus: Any, channel: str, duration: float, signals: Callable[[float], dict[str, Any]],
         final: Callable[[float], dict[str, Any]], step_s: float, stop: _Stop | None,
         ack_timeout: float, progress: IO[str] | None) -> tuple[list[candump.Frame], Stats, float]:
    import can

    stop = stop or _Stop()
    step_msg = db.get_message_by_name(STEP)
    period = db.get_message_by_name(MESSAGE).cycle_time / 1000.0
    per = round(period / step_s)
    if per < 1 or abs(per * step_s - period) > 1e-9:
        raise ValueError(f"the step ({step_s * 1e3:g} ms) must divide {MESSAGE}'s cycle time ({period * 1e3:g} ms)")
    size_us = int(round(step_s * 1e6))
    ack = db.get_message_by_name(END_ACK[0])
    tcu_ack = db.get_message_by_name(TCU_ACK[0])
    turn_raw = {str(v): k for k, v in step_msg.get_signal_by_name("SIM_StepNode").choices.items()}
    frames: list[candump.Frame] = []
    stats = Stats()
    drv = _Logged(bus, db, stats, frames, channel)
    last = int(round(duration / step_s))
    recv = _receiver(bus)
    tagger = Tagger(db)
    # Locals for the loop below (a dozen frames per step, and the VM's CPU is slow).
    append, Frame, mono, Message, send = frames.append, candump.Frame, time.monotonic, can.Message, bus.send
    enc_step, step_id = step_msg.encode, step_msg.frame_id
    ack_id, tcu_ack_id = ack.frame_id, tcu_ack.frame_id
    ack_ids = (ack_id, tcu_ack_id)
    driver_frames_max = int(step_msg.get_signal_by_name("SIM_StepDriverFrames").maximum)
    receive = tagger.receive
    tcu_turn = turn_raw["Tcu"]
    wall0 = mono()
    next_progress = wall0 + 1.0
    own = 0  # our frames of the step before, counted in the next SIM_Step
    for n in range(last + 1):
        if stop.requested:
            break
        t = n * step_s
        drv.t = t
        data = bytes(enc_step({"SIM_StepNumber": n, "SIM_StepSize": size_us, "SIM_StepNode": tcu_turn,
                               "SIM_StepDriverFrames": min(own, driver_frames_max)},
                              scaling=False, strict=False))
        number = n.to_bytes(4, "little")
        send(Message(arbitration_id=step_id, is_extended_id=False, data=data))
        append(Frame(t, channel, step_id, False, data))
        tagger.step = n
        deadline = mono() + ack_timeout
        acked: set[int] = set()
        # The step ends with both acknowledgements, in either order, and every frame
        # they count (see Tagger).
        while len(acked) < 2 or not tagger.complete():
            got = recv(max(0.0, deadline - mono()))
            if got is None:
                raise LockstepError(_missing(n, t, acked, tcu_ack_id, tagger, ack_timeout, channel))
            can_id, ext, data = got
            if can_id < 0:
                continue  # error or remote frame: not recorded (as candump -L shows data frames)
            if receive(can_id, ext, data) and can_id in ack_ids and data[:4] == number:
                acked.add(can_id)
        # Our frames of step n go out only now: both nodes have taken their turn n, so
        # none of them can arrive at a node before SIM_Step n (nor be taken for step n + 1's).
        before = len(frames)
        if n % per == 0:
            drv.send(final(t) if n + per > last else signals(t))
        own = len(frames) - before
        for can_id, ext, data in tagger.take(n):
            append(Frame(t, channel, can_id, ext, data))
        if progress is not None and time.monotonic() >= next_progress:
            wall = time.monotonic() - wall0
            print(f"\rlockstep t = {t:6.2f} s of {duration:g} s, {t / wall if wall else 0:.1f}x real time ",
                  end="", file=progress, flush=True)
            next_progress += 1.0
    if progress is not None:
        print(file=progress)
    stats.reordered, stats.uncounted = tagger.late, tagger.uncounted
    return frames, stats, time.monotonic() - wall0
