"""Lockstep time over a real bus: dct-replay as the clock of `tcu` and `plant`.

With ``--clock lockstep`` the nodes never look at the wall clock: time is the
step number times the step size, and it advances only when the driver says so,
with the DBC's SIM_Step frame.  One step n (virtual time t = n * step):

  1. ``SIM_Step(n, Tcu)``, then our DRV_Inputs of t (at its DBC cycle time);
  2. the TCU hands itself every frame tagged with an earlier step (a frame is
     tagged with the last SIM_Step seen before it), runs its timers up to t,
     sends its frames and ``SIM_TcuAck(n)``;
  3. on that acknowledgement the plant does the same and sends ``SIM_PlantAck(n)``,
     which ends the step (the plant's turn needs no round trip through Python).

So a node computes step n from what was sent up to step n - 1 (the order of the
in-process lockstep of dct-sim), only one node sends at a time, and everything
it sends comes before its acknowledgement: the frames, their bytes and their
order are the same on every run.  The recording carries virtual timestamps
(t of the step a frame belongs to), our own frames logged as we send them,
everyone else's in arrival order.  Nothing waits for the wall clock: the run
takes as long as the nodes and this script need per step.
"""

from __future__ import annotations

import time
from typing import IO, Any, Callable

from . import candump
from .drive import MESSAGE, E2ESender, Stats, _Stop

STEP = "SIM_Step"
END_ACK = ("SIM_PlantAck", "SIM_PlantAckStep")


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
    tcu_ack_id = db.get_message_by_name("SIM_TcuAck").frame_id
    turn_raw = {str(v): k for k, v in step_msg.get_signal_by_name("SIM_StepNode").choices.items()}
    frames: list[candump.Frame] = []
    stats = Stats()
    drv = _Logged(bus, db, stats, frames, channel)
    last = int(round(duration / step_s))
    recv = _receiver(bus)
    # Locals for the loop below (a dozen frames per step, and the VM's CPU is slow).
    append, Frame, mono, Message, send = frames.append, candump.Frame, time.monotonic, can.Message, bus.send
    enc_step, enc_ack, step_id, ack_id = step_msg.encode, ack.encode, step_msg.frame_id, ack.frame_id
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
        expect = bytes(enc_ack({sig: n}, scaling=False, strict=False))
        send(Message(arbitration_id=step_id, is_extended_id=False, data=data))
        append(Frame(t, channel, step_id, False, data))
        if n % per == 0:
            drv.send(final(t) if n + per > last else signals(t))
        deadline = mono() + ack_timeout
        tcu_acked = False
        while True:
            got = recv(max(0.0, deadline - mono()))
            if got is None:
                who = "plant" if tcu_acked else "tcu"
                raise LockstepError(f"no {'SIM_PlantAck' if tcu_acked else 'SIM_TcuAck'} for step {n} (t = {t:.3f} s) "
                                    f"within {ack_timeout:g} s: is the {who} running with --clock lockstep on {channel}?")
            can_id, ext, data = got
            if can_id < 0:
                continue  # error or remote frame: not recorded (as candump -L shows data frames)
            append(Frame(t, channel, can_id, ext, data))
            if can_id == tcu_ack_id and not ext:
                tcu_acked = True
            elif can_id == ack_id and not ext and data == expect:
                break
        if progress is not None and time.monotonic() >= next_progress:
            wall = time.monotonic() - wall0
            print(f"\rlockstep t = {t:6.2f} s of {duration:g} s, {t / wall if wall else 0:.1f}x real time ",
                  end="", file=progress, flush=True)
            next_progress += 1.0
    if progress is not None:
        print(file=progress)
    return frames, stats, time.monotonic() - wall0
