"""Lockstep time over a real bus: dct-replay as the clock of `tcu` and `plant`.

With ``--clock lockstep`` the nodes never look at the wall clock: time is the
step number times the step size, and it advances only when the driver says so,
with the DBC's SIM_Step frame.  One step n (virtual time t = n * step):

  1. ``SIM_Step(n, Tcu)``, then our DRV_Inputs of t (at its DBC cycle time);
  2. the TCU hands itself every frame tagged with an earlier step, runs its
     timers up to t, sends its frames and ``SIM_TcuAck(n)``;
  3. on that acknowledgement the plant does the same and sends ``SIM_PlantAck(n)``,
     which ends the step (the plant's turn needs no round trip through Python).

A frame is tagged with the step its sender sent it in, by that sender's own
control frames (see Tagger): on vcan with several CPUs, only each sender's own
frames keep their order at a receiver.  So a node waits for every other sender's
closing frame of step n - 1 before its turn n (the TCU: SIM_Step n and
SIM_PlantAck n - 1; the plant: SIM_TcuAck n and SIM_Step n, in either order), and
computes step n from what was sent up to step n - 1 (the order of the in-process
lockstep of dct-sim).  Only one node sends at a time, and everything it sends
comes before its acknowledgement: the frames and their bytes are the same on every
run, and the recording puts each step's frames in a canonical order (Tagger.take),
with virtual timestamps (t of the step).  Nothing waits for the wall clock: the
run takes as long as the nodes and this script need per step.
"""

from __future__ import annotations

import time
from typing import IO, Any, Callable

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

    The bus gives no order across senders (vcan on several CPUs hands each sender's
    frames to the receivers through that sender's CPU), only each sender's own order.
    So a frame is tagged by its sender's control frames: the TCU's with the last
    SIM_TcuAck seen + 1, the plant's with the last SIM_PlantAck seen + 1, any other
    (driver side, unknown IDs) with the current step.  A step's frames are logged
    SIM_Step and our own frames first (as sent), then the other driver-side frames,
    the TCU's and SIM_TcuAck, the plant's and SIM_PlantAck, each sender's in arrival
    order: on one CPU, the order they arrive in."""

    def __init__(self, db: Any) -> None:
        self.sender = {m.frame_id: m.senders[0] for m in db.messages if m.senders and not m.is_extended_frame}
        self.ack_ids = {db.get_message_by_name(TCU_ACK[0]).frame_id: "TCU",
                        db.get_message_by_name(END_ACK[0]).frame_id: "PLANT"}
        self.last_ack = {"TCU": -1, "PLANT": -1}
        self.step = 0
        # sender -> [(step, (id, extended, data))] in arrival order; acknowledgements apart
        self.pending: dict[str, list[tuple[int, tuple[int, bool, bytes]]]] = {s: [] for s in SENDERS}
        self.acks: dict[str, list[tuple[int, tuple[int, bool, bytes]]]] = {s: [] for s in SENDERS}

    def receive(self, can_id: int, ext: bool, data: bytes) -> bool:
        """Tags a received frame; True for an acknowledgement (of any step)."""
        frame = (can_id, ext, data)
        who = None if ext else self.ack_ids.get(can_id)
        if who is not None and len(data) >= 4:
            n = int.from_bytes(data[:4], "little")  # SIM_*AckStep: bits 0..31, little endian
            self.last_ack[who] = n
            self.acks[who].append((n, frame))
            return True
        who = "DRIVER" if ext else self.sender.get(can_id, "DRIVER")
        tag = self.step if who == "DRIVER" else self.last_ack[who] + 1
        self.pending[who].append((tag, frame))
        return False

    def take(self, n: int) -> list[tuple[int, bool, bytes]]:
        """The received frames of steps up to n, in the canonical order."""
        out: list[tuple[int, bool, bytes]] = []
        for who in SENDERS:
            for queue in (self.pending[who], self.acks[who]):
                out.extend(f for k, f in queue if k <= n)
                queue[:] = [(k, f) for k, f in queue if k > n]
        return out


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


def run(db: Any, bus: Any, channel: str, duration: float, signals: Callable[[float], dict[str, Any]],
        final: Callable[[float], dict[str, Any]], step_s: float = 0.01, stop: _Stop | None = None,
        ack_timeout: float = 5.0, progress: IO[str] | None = None) -> tuple[list[candump.Frame], Stats, float]:
    """Step the bus from t = 0 to ``duration``; returns (recording, sender stats, wall seconds).

    ``signals(t)`` are the DRV_Inputs values at t; the last DRV_Inputs frame carries
    ``final(t)`` (foot off), as the real-time replay ends.  Raises LockstepError when a
    node does not acknowledge within ``ack_timeout`` s (wall clock)."""
    import can

    stop = stop or _Stop()
    step_msg = db.get_message_by_name(STEP)
    period = db.get_message_by_name(MESSAGE).cycle_time / 1000.0
    per = round(period / step_s)
    if per < 1 or abs(per * step_s - period) > 1e-9:
        raise ValueError(f"the step ({step_s * 1e3:g} ms) must divide {MESSAGE}'s cycle time ({period * 1e3:g} ms)")
    size_us = int(round(step_s * 1e6))
    ack, sig = db.get_message_by_name(END_ACK[0]), END_ACK[1]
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
    enc_step, enc_ack, enc_tcu_ack, step_id = step_msg.encode, ack.encode, tcu_ack.encode, step_msg.frame_id
    ack_id, tcu_ack_id = ack.frame_id, tcu_ack.frame_id
    receive = tagger.receive
    tcu_turn = turn_raw["Tcu"]
    wall0 = mono()
    next_progress = wall0 + 1.0
    for n in range(last + 1):
        if stop.requested:
            break
        t = n * step_s
        drv.t = t
        data = bytes(enc_step({"SIM_StepNumber": n, "SIM_StepSize": size_us, "SIM_StepNode": tcu_turn},
                              scaling=False, strict=False))
        expect = {tcu_ack_id: bytes(enc_tcu_ack({TCU_ACK[1]: n}, scaling=False, strict=False)),
                  ack_id: bytes(enc_ack({sig: n}, scaling=False, strict=False))}
        send(Message(arbitration_id=step_id, is_extended_id=False, data=data))
        append(Frame(t, channel, step_id, False, data))
        tagger.step = n
        if n % per == 0:
            drv.send(final(t) if n + per > last else signals(t))
        deadline = mono() + ack_timeout
        acked: set[int] = set()
        # The step ends with both acknowledgements, in either order (see Tagger).
        while len(acked) < 2:
            got = recv(max(0.0, deadline - mono()))
            if got is None:
                tcu_done = tcu_ack_id in acked
                who = "plant" if tcu_done else "tcu"
                raise LockstepError(f"no {'SIM_PlantAck' if tcu_done else 'SIM_TcuAck'} for step {n} "
                                    f"(t = {t:.3f} s) within {ack_timeout:g} s: is the {who} running with "
                                    f"--clock lockstep on {channel}?")
            can_id, ext, data = got
            if can_id < 0:
                continue  # error or remote frame: not recorded (as candump -L shows data frames)
            if receive(can_id, ext, data) and expect.get(can_id) == data:
                acked.add(can_id)
        for can_id, ext, data in tagger.take(n):
            append(Frame(t, channel, can_id, ext, data))
        if progress is not None and time.monotonic() >= next_progress:
            wall = time.monotonic() - wall0
            print(f"\rlockstep t = {t:6.2f} s of {duration:g} s, {t / wall if wall else 0:.1f}x real time ",
                  end="", file=progress, flush=True)
            next_progress += 1.0
    if progress is not None:
        print(file=progress)
    return frames, stats, time.monotonic() - wall0
