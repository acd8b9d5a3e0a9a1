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

A batch of steps (``batch``, the default BATCH) saves the round trip through Python per
step: our frames depend on the time only, so SIM_Step n and our DRV_Inputs of step n
go out at once, for every step of the batch, and we wait only for the acknowledgements
of its last step.  The nodes queue the turns and take them one after another, each
with the frames of earlier steps only, so they get the same frames at the same turns
and the recording is the same, byte for byte, as one step at a time.  On SocketCAN we
sleep on a second socket that hears only SIM_PlantAck (a kernel filter) and read the
batch's frames afterwards without waiting, instead of waking up for each frame.  A
batch needs our frames to keep their order on the bus (this process pinned to one CPU,
see _one_cpu): they go out back to back, and a SIM_Step's count sorts out a frame
overtaken by one closing frame, not by two; unpinned, we run one step at a time.
Another sender on our side of the bus (a diagnostic tester) is a race in a batch: we
tag its frames with the batch's last step, the nodes with the last SIM_Step they
had seen.  Run such a bus with ``batch=1``.

A frame is tagged with the step its sender sent it in, by that sender's own
closing frames (see Tagger), which count the step's frames: on vcan a frame can
overtake an earlier one of the same sender (frames are queued per CPU), so no
arrival order is trusted.  A node waits for every other sender's frames of step
n - 1 before its turn n (the TCU: SIM_Step n and SIM_PlantAck n - 1; the plant:
SIM_TcuAck n, every TCU frame of step n, and SIM_Step n, in either order), and
computes step n from what was sent up to step n - 1 (the order of the in-process
lockstep of dct-sim).  The nodes take turns, and one step at a time nobody sends a
frame of step n + 1 before every receiver holds all of step n (in a batch our own
frames go ahead, in order): the frames and their bytes are the same on every run, and the recording puts each step's frames in a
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
#: Steps per batch by default. Over udp_multicast on this project's 2-core host a batch of
#: 10 took the paper's 10 s upshift in 0.28-0.32 s against 0.37-0.48 s one step at a
#: time (python -m dct_tools.lockstep_many, twice each, twice; 5 and 25 as 10): a round
#: trip costs its wake-ups' latency. In the VM on the instruction-count clock, where idle time costs
#: nothing, 1 and 5 gave 12.1-12.2x real time and 25 11.5-11.7x (tools/bench-lockstep):
#: there the cost is each frame's work, and the nodes' wake-ups on SIM_Steps ahead of
#: their turn add a little. 10 steps are about 130 frames, which a socket holds with
#: room to spare once its receive buffer is raised (_raise_rcvbuf).
BATCH = 10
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
        #: frames an acknowledgement counted that had not arrived by the sender's next one
        #: (lost on the way to us: a receive buffer overrun)
        self.lost = 0
        self.step = 0
        # sender -> [(step, (id, extended, data))] in arrival order; acknowledgements apart
        self.pending: dict[str, list[tuple[int, tuple[int, bool, bytes]]]] = {s: [] for s in SENDERS}
        self.acks: dict[str, list[tuple[int, tuple[int, bool, bytes]]]] = {s: [] for s in SENDERS}
        #: queues (by id) whose tags did not grow in arrival order
        self._mixed: set[int] = set()

    def receive(self, can_id: int, ext: bool, data: bytes) -> bool:
        """Tags a received frame; True for an acknowledgement (of any step)."""
        frame = (can_id, ext, data)
        who = None if ext else self.ack_ids.get(can_id)
        if who is not None and len(data) >= 4:
            # SIM_*AckStep: bits 0..31, SIM_*AckFrames: bits 32..47, little endian
            n = int.from_bytes(data[:4], "little")
            counted = int.from_bytes(data[4:6], "little")
            # An acknowledgement skipped (a batch looks only at its last one) is lost too.
            self.lost += self.owed[who] + max(0, n - self.last_ack[who] - 1)
            self.last_ack[who] = max(n, self.last_ack[who])
            self._append(self.acks[who], n, frame)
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
        self._append(self.pending[who], tag, frame)
        return False

    def complete(self) -> bool:
        """True when every frame the last acknowledgements counted has arrived."""
        return not any(self.owed.values())

    def take(self, n: int) -> list[tuple[int, bool, bytes]]:
        """The received frames of steps up to n, in the canonical order."""
        out: list[tuple[int, bool, bytes]] = []
        for who in SENDERS:
            for queue in (self.pending[who], self.acks[who]):
                if id(queue) in self._mixed:
                    out.extend(f for k, f in queue if k <= n)
                    queue[:] = [(k, f) for k, f in queue if k > n]
                    if all(a[0] <= b[0] for a, b in zip(queue, queue[1:])):
                        self._mixed.discard(id(queue))
                    continue
                # In order, the frames of steps up to n are a prefix: a batch of B steps
                # costs B prefixes, not B scans of all its frames.
                i = 0
                while i < len(queue) and queue[i][0] <= n:
                    i += 1
                out.extend(f for _, f in queue[:i])
                del queue[:i]
        return out

    def _append(self, queue: list[tuple[int, tuple[int, bool, bytes]]], tag: int,
                frame: tuple[int, bool, bytes]) -> None:
        # A sender's tags only grow in arrival order (a late frame takes its sender's last
        # acknowledgement, an open one the step after it, and a node acknowledges its steps
        # in order); acknowledgements out of order (an impostor's) mark the queue mixed.
        if queue and tag < queue[-1][0]:
            self._mixed.add(id(queue))
        queue.append((tag, frame))


def _os_socket(bus: Any) -> bool:
    """True for a bus on an operating-system socket (SocketCAN, udp_multicast), whose
    frames the kernel can reorder; False for python-can's in-process virtual bus."""
    try:
        fd = bus.fileno()
    except (AttributeError, NotImplementedError, OSError):
        return False
    return isinstance(fd, int) and fd >= 0


@contextlib.contextmanager
def _one_cpu(bus: Any) -> Iterator[bool]:
    """On a bus with an OS socket, runs on one CPU, as the nodes do with --clock
    lockstep (dct-io's ``pin_to_one_cpu``): vcan and loopback queue a frame on the
    sending CPU, so a sender moved to another CPU between SIM_Step and its DRV_Inputs
    could see the second overtake the first.  The last CPU this process may use, where
    the nodes take the first: with two or more, we record a batch while they compute
    (over udp_multicast on the 2-core host the paper's upshift took 0.28-0.32 s in
    batches of 10, against 0.40-0.51 s on the nodes' CPU).  Yields whether our frames
    keep their order (pinned, or a bus that keeps it).  The old mask is restored
    afterwards (child processes started later inherit it)."""
    if not _os_socket(bus):
        yield True
        return
    if not hasattr(os, "sched_setaffinity"):
        yield False
        return
    old = os.sched_getaffinity(0)
    try:
        os.sched_setaffinity(0, {max(old)})
    except OSError:
        old = set()  # cannot pin: one step at a time, the count in SIM_Step still tags every frame right
    try:
        yield bool(old)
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


#: Receive buffer asked for [bytes]: a frame takes about 1 KiB of it (its socket buffer),
#: and a batch of BATCH steps about 130 frames; the default (208 KiB on Linux) was
#: overrun by a batch of 25 over udp_multicast, where our own frames come back too.
RCVBUF = 1 << 20


def _raise_rcvbuf(bus: Any) -> None:
    """Room for a batch's frames in the bus's socket, which hold them until we read them:
    SO_RCVBUFFORCE as root, else SO_RCVBUF (up to the kernel's rmem_max). A bus without a
    socket (python-can's virtual bus) keeps its own queue."""
    import socket

    if not _os_socket(bus):
        return
    # fromfd duplicates the descriptor: the option is set on the bus's socket, and only
    # the duplicate is closed.
    with socket.fromfd(bus.fileno(), socket.AF_INET, socket.SOCK_DGRAM) as sock:
        for opt in (getattr(socket, "SO_RCVBUFFORCE", 33), socket.SO_RCVBUF):
            try:
                sock.setsockopt(socket.SOL_SOCKET, opt, RCVBUF)
                return
            except OSError:
                continue


def _ack_waiter(bus: Any, channel: str, ack_id: int) -> Callable[[float], int | None] | None:
    """On SocketCAN: wait(timeout) -> the step number of the next SIM_PlantAck, or None on
    timeout, from a second socket that the kernel's filter lets hear only that ID; else
    None (other buses filter in Python, which wakes for every frame anyway)."""
    if type(bus).__name__ != "SocketcanBus":
        return None
    import select

    import can
    from can.interfaces.socketcan.socketcan import dissect_can_frame

    try:
        waiter = can.Bus(interface="socketcan", channel=channel,
                         can_filters=[{"can_id": ack_id, "can_mask": 0x7FF, "extended": False}])
    except (can.CanError, OSError):
        return None
    sock = waiter.socket

    def wait(timeout: float) -> int | None:
        ready, _, _ = select.select([sock], [], [], timeout)
        if not ready:
            return None
        _id, _length, _flags, data = dissect_can_frame(sock.recv(72))
        return int.from_bytes(data[:4], "little")  # SIM_PlantAckStep: bits 0..31, as Tagger reads it

    wait.close = waiter.shutdown  # type: ignore[attr-defined]
    return wait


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

    import socket

    def fast(timeout: float) -> tuple[int, bool, bytes] | None:
        # A frame already queued is read without select (in a batch, most are).
        try:
            raw = sock.recv(72, socket.MSG_DONTWAIT)
        except BlockingIOError:
            ready, _, _ = select.select([sock], [], [], timeout)
            if not ready:
                return None
            raw = sock.recv(72)
        can_id, length, _flags, data = dissect_can_frame(raw)
        if can_id & (k.CAN_ERR_FLAG | k.CAN_RTR_FLAG):
            return (-1, False, b"")
        ext = bool(can_id & k.CAN_EFF_FLAG)
        # linux/can.h: CAN_EFF_MASK 0x1FFFFFFF, CAN_SFF_MASK 0x7FF
        return (can_id & (0x1FFFFFFF if ext else 0x7FF), ext, bytes(data[:length]))
    return fast


def _missing(tagger: Tagger, end: int, acked: set[int], tcu_ack_id: int, timeout: float,
             channel: str, batch: int = 1) -> str:
    """Why the batch up to step ``end`` did not end within the timeout, for LockstepError."""
    if len(acked) == 2:
        owed = ", ".join(f"{k} of the {who}'s" for who, k in tagger.owed.items() if k)
        return (f"step {end}: both acknowledgements arrived, but not {owed} frames they count, within "
                f"{timeout:g} s: a frame was lost on {channel} (receive buffer overrun?)")
    # The first step a node has not acknowledged: the TCU's turn comes before the plant's.
    tcu, plant = tagger.last_ack["TCU"], tagger.last_ack["PLANT"]
    if plant > tcu:
        # The plant takes its turn only on the TCU's acknowledgement: that one was sent.
        return (f"SIM_TcuAck for step {tcu + 1} never reached us, though the plant acknowledged step {plant}: "
                f"lost on {channel} (receive buffer overrun? try a smaller batch)")
    who, msg, n = ("tcu", "SIM_TcuAck", tcu + 1) if tcu <= plant else ("plant", "SIM_PlantAck", plant + 1)
    # A node from before batches dropped a turn whose SIM_Step came ahead of it.
    old = f" (a {who} older than batches of steps needs --batch 1)" if batch > 1 and n > 0 else ""
    return (f"no {msg} for step {n} within {timeout:g} s: is the {who} running with "
            f"--clock lockstep on {channel}?{old}")


def run(db: Any, bus: Any, channel: str, duration: float, signals: Callable[[float], dict[str, Any]],
        final: Callable[[float], dict[str, Any]], step_s: float = 0.01, stop: _Stop | None = None,
        ack_timeout: float = 5.0, progress: IO[str] | None = None,
        batch: int = BATCH) -> tuple[list[candump.Frame], Stats, float]:
    """Step the bus from t = 0 to ``duration``; returns (recording, sender stats, wall seconds).

    ``signals(t)`` are the DRV_Inputs values at t; the last DRV_Inputs frame carries
    ``final(t)`` (foot off), as the real-time replay ends.  ``batch`` steps go out at
    once (1: a round trip per step; the recording is the same).  Raises LockstepError
    when no acknowledgement comes within ``ack_timeout`` s (wall clock) of the one
    before while a node owes one, or when a frame the nodes sent did not reach us."""
    if batch < 1:
        raise ValueError(f"the batch must be at least 1 step, got {batch}")
    if type(bus).__name__ == "UdpMulticastBus":
        bus = _WithoutEcho(bus)
    with _one_cpu(bus) as in_order:
        if batch > 1 and not in_order:
            # A batch's SIM_Steps and DRV_Inputs go out back to back: a SIM_Step count
            # sorts out one frame overtaken, not a frame overtaken by two steps.
            batch = 1
            if progress is not None:
                print("lockstep: cannot pin to one CPU, so our frames could overtake each other: "
                      "one step at a time (--batch 1)", file=progress)
        return _run(db, bus, channel, duration, signals, final, step_s, stop, ack_timeout, progress, batch)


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
         ack_timeout: float, progress: IO[str] | None, batch: int) -> tuple[list[candump.Frame], Stats, float]:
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
    if batch > 1:
        _raise_rcvbuf(bus)
    waiter = _ack_waiter(bus, channel, ack.frame_id) if batch > 1 else None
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
    first = 0
    try:
        while first <= last and not stop.requested:
            end = min(first + batch, last + 1) - 1
            # Our frames of each step of the batch, SIM_Step first: with batch = 1 the
            # DRV_Inputs go out only once both nodes have taken their turn (below).
            ours: list[list[candump.Frame]] = []
            for n in range(first, end + 1):
                t = n * step_s
                data = bytes(enc_step({"SIM_StepNumber": n, "SIM_StepSize": size_us, "SIM_StepNode": tcu_turn,
                                       "SIM_StepDriverFrames": min(own, driver_frames_max)},
                                      scaling=False, strict=False))
                send(Message(arbitration_id=step_id, is_extended_id=False, data=data))
                drv.t, drv.frames = t, [Frame(t, channel, step_id, False, data)]
                ours.append(drv.frames)
                if batch > 1:
                    own = _send_own(drv, n, per, last, signals, final, t)
            tagger.step = end
            number = end.to_bytes(4, "little")
            # Each acknowledgement is due within ack_timeout of the one before it.
            deadline = mono() + ack_timeout
            waited = waiter is not None
            if waited:
                # Asleep until the plant acknowledges the batch's last step (it does so
                # after the TCU's acknowledgement of it): its frames are queued by then.
                while True:
                    got_n = waiter(max(0.0, deadline - mono()))
                    if got_n is None:
                        deadline = mono()  # timed out: only what is queued is read below
                        break
                    if got_n == end:
                        break
                    deadline = mono() + ack_timeout
            acked: set[int] = set()
            # The batch ends with both acknowledgements of its last step, in either order,
            # and every frame they count (see Tagger).
            while len(acked) < 2 or not tagger.complete():
                got = recv(max(0.0, deadline - mono()))
                if got is None:
                    raise LockstepError(_missing(tagger, end, acked, tcu_ack_id, ack_timeout, channel, batch))
                can_id, ext, data = got
                if can_id < 0:
                    continue  # error or remote frame: not recorded (as candump -L shows data frames)
                if receive(can_id, ext, data):
                    if not waited:
                        # read as they come; after the waiter they were queued, and the
                        # waiter has already timed the plant's
                        deadline = mono() + ack_timeout
                    if can_id in ack_ids and data[:4] == number:
                        acked.add(can_id)
            if tagger.lost:
                raise LockstepError(f"steps {first}..{end} (t = {first * step_s:.3f}..{end * step_s:.3f} s): "
                                    f"{tagger.lost} frames or acknowledgements the nodes sent never reached us on "
                                    f"{channel} (receive buffer overrun? try a smaller batch), or another sender "
                                    f"acknowledged a step in a node's name")
            if batch == 1:
                # Our frames of step n go out only now: both nodes have taken their turn n, so
                # none of them can arrive at a node before SIM_Step n (nor be taken for step n + 1's).
                own = _send_own(drv, end, per, last, signals, final, end * step_s)
            for n, mine in zip(range(first, end + 1), ours):
                t = n * step_s
                frames.extend(mine)
                for can_id, ext, data in tagger.take(n):
                    append(Frame(t, channel, can_id, ext, data))
            first = end + 1
            if progress is not None and mono() >= next_progress:
                wall = mono() - wall0
                t = end * step_s
                print(f"\rlockstep t = {t:6.2f} s of {duration:g} s, {t / wall if wall else 0:.1f}x real time ",
                      end="", file=progress, flush=True)
                next_progress += 1.0
    finally:
        if waiter is not None:
            waiter.close()  # type: ignore[attr-defined]
    if progress is not None:
        print(file=progress)
    stats.reordered, stats.uncounted = tagger.late, tagger.uncounted
    return frames, stats, time.monotonic() - wall0


def _send_own(drv: _Logged, n: int, per: int, last: int, signals: Callable[[float], dict[str, Any]],
              final: Callable[[float], dict[str, Any]], t: float) -> int:
    """Sends our frames of step n (DRV_Inputs at its cycle time, the foot off in the last
    one) into the step's recording; how many went out, for the next SIM_Step's count."""
    before = len(drv.frames)
    if n % per == 0:
        drv.send(final(t) if n + per > last else signals(t))
    return len(drv.frames) - before
