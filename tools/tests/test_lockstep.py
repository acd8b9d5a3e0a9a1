"""dct-replay's lockstep clock (dct_tools/lockstep.py) against fake nodes on python-can's
virtual bus: the step protocol's order, virtual timestamps, identical runs, and a clear
error when a node does not answer."""
from __future__ import annotations

import threading

import can
import pytest

from dct_tools import load_db, lockstep

db = load_db()


class FakeNode(threading.Thread):
    """Answers its SIM_Step turns like tcu/plant --clock lockstep: one status frame, then the ack."""

    def __init__(self, channel: str, turn: str, status: str, ack: str, ack_sig: str) -> None:
        super().__init__(daemon=True)
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.turn, self.status, self.ack, self.ack_sig = turn, db.get_message_by_name(status), db.get_message_by_name(ack), ack_sig
        self.stop = threading.Event()
        self.seen_drv = 0

    def run(self) -> None:
        step = db.get_message_by_name("SIM_Step")
        while not self.stop.is_set():
            m = self.bus.recv(timeout=0.05)
            if m is None:
                continue
            if m.arbitration_id == db.get_message_by_name("DRV_Inputs").frame_id:
                self.seen_drv += 1
            if self.turn == "Tcu" and m.arbitration_id == step.frame_id:
                d = step.decode(m.data)
                if str(d["SIM_StepNode"]) != "Tcu":
                    continue
                n = d["SIM_StepNumber"]
            elif self.turn == "Plant" and m.arbitration_id == db.get_message_by_name("SIM_TcuAck").frame_id:
                n = db.decode_message("SIM_TcuAck", m.data)["SIM_TcuAckStep"]  # the plant follows the TCU
            else:
                continue
            self.bus.send(can.Message(arbitration_id=self.status.frame_id, is_extended_id=False,
                                      data=bytes([n % 256]) + bytes(self.status.length - 1)))
            self.bus.send(can.Message(arbitration_id=self.ack.frame_id, is_extended_id=False,
                                      data=self.ack.encode({self.ack_sig: n, self.ack_sig.replace("Step", "Frames"): 1})))

    def close(self) -> None:
        self.stop.set()
        self.join(timeout=1)
        self.bus.shutdown()


def one_run(channel: str, batch: int = lockstep.BATCH):
    nodes = [FakeNode(channel, "Tcu", "TCU_Status", "SIM_TcuAck", "SIM_TcuAckStep"),
             FakeNode(channel, "Plant", "DCT_Status", "SIM_PlantAck", "SIM_PlantAckStep")]
    for n in nodes:
        n.start()
    bus = can.Bus(interface="virtual", channel=channel)
    try:
        frames, stats, _ = lockstep.run(db, bus, channel, 0.05, lambda t: {"DRV_ThrottlePedal": 25.0, "DRV_Selector": "D"},
                                        lambda t: {"DRV_ThrottlePedal": 0.0, "DRV_Selector": "D"}, step_s=0.01,
                                        batch=batch)
    finally:
        bus.shutdown()
        for n in nodes:
            n.close()
    return frames, stats


def test_every_step_runs_tcu_then_plant_with_virtual_timestamps():
    frames, stats = one_run("ls-order")
    names = [db.get_message_by_frame_id(f.arbitration_id).name for f in frames]
    per_step = ["SIM_Step", "DRV_Inputs", "TCU_Status", "SIM_TcuAck", "DCT_Status", "SIM_PlantAck"]
    assert names == per_step * 6  # steps 0..5 for 0.05 s at 10 ms
    assert [f.timestamp for f in frames[::6]] == pytest.approx([0.0, 0.01, 0.02, 0.03, 0.04, 0.05])
    assert stats.sent == 6 and stats.send_errors == 0
    drv = [db.decode_message("DRV_Inputs", f.data) for f, n in zip(frames, names) if n == "DRV_Inputs"]
    assert [d["DRV_ThrottlePedal"] for d in drv] == [25.0] * 5 + [0.0]  # the last frame: foot off
    assert [d["DRV_Inputs_AliveCounter"] for d in drv] == [0, 1, 2, 3, 4, 5]


def test_two_runs_give_the_same_frames_in_the_same_order():
    a, _ = one_run("ls-repeat-a")
    b, _ = one_run("ls-repeat-b")
    strip = [(f.timestamp, f.arbitration_id, f.data) for f in a]
    assert strip == [(f.timestamp, f.arbitration_id, f.data) for f in b]


def test_a_batch_records_what_one_step_at_a_time_records():
    # 6 steps: batches of 4 and 2, against a round trip per step
    a, sa = one_run("ls-batch-1", batch=1)
    b, sb = one_run("ls-batch-4", batch=4)
    assert len(a) == 36
    assert [(f.timestamp, f.arbitration_id, f.data) for f in a] == [(f.timestamp, f.arbitration_id, f.data) for f in b]
    assert (sa.sent, sb.sent) == (6, 6)


def test_the_batch_must_be_at_least_one_step():
    bus = can.Bus(interface="virtual", channel="ls-batch-0")
    try:
        with pytest.raises(ValueError, match="at least 1 step"):
            lockstep.run(db, bus, "ls-batch-0", 0.05, lambda t: {}, lambda t: {}, batch=0)
    finally:
        bus.shutdown()


def test_a_frame_that_never_arrives_is_counted_as_lost_at_the_next_acknowledgement():
    # In a batch the driver looks at the acknowledgements only after its last step: a
    # frame step 0's acknowledgement counted and that had not come by step 1's is lost.
    tagger = lockstep.Tagger(db)
    status, tcu_ack = (db.get_message_by_name(n).frame_id for n in ("TCU_Status", "SIM_TcuAck"))
    tagger.receive(status, False, b"a0")
    tagger.receive(tcu_ack, False, (0).to_bytes(4, "little") + (2).to_bytes(2, "little"))
    tagger.receive(status, False, b"a1")  # step 0's second frame, late
    tagger.receive(tcu_ack, False, (1).to_bytes(4, "little") + (2).to_bytes(2, "little"))
    assert tagger.lost == 0
    tagger.receive(status, False, b"b1")  # one of step 1's two
    tagger.receive(tcu_ack, False, (2).to_bytes(4, "little") + (0).to_bytes(2, "little"))
    assert tagger.lost == 1 and tagger.complete()


def test_a_missing_node_is_a_clear_error():
    bus = can.Bus(interface="virtual", channel="ls-nobody")
    try:
        with pytest.raises(lockstep.LockstepError, match=r"no SIM_TcuAck for step 0 .*--clock lockstep"):
            lockstep.run(db, bus, "ls-nobody", 0.05, lambda t: {}, lambda t: {}, step_s=0.01, ack_timeout=0.2)
    finally:
        bus.shutdown()


def test_the_step_must_divide_the_driver_cycle():
    bus = can.Bus(interface="virtual", channel="ls-bad-step")
    try:
        with pytest.raises(ValueError, match="must divide"):
            lockstep.run(db, bus, "ls-bad-step", 0.05, lambda t: {}, lambda t: {}, step_s=0.003)
    finally:
        bus.shutdown()


class ScriptedBus:
    """A bus as a multi-CPU vcan may deliver it to the recorder: after each SIM_Step n,
    the plant's frame of step n first, its SIM_PlantAck before the TCU's frames, and the
    TCU's SIM_TcuAck before its own TCU_Diag (frames are queued per CPU, and a sender
    that moved to another CPU between two sends sees the second overtake the first)."""

    def __init__(self) -> None:
        self.queue: list[can.Message] = []
        self.sent: list[can.Message] = []

    def send(self, msg: can.Message) -> None:
        self.sent.append(msg)
        if msg.arbitration_id != db.get_message_by_name("SIM_Step").frame_id:
            return
        n = db.decode_message("SIM_Step", msg.data)["SIM_StepNumber"]

        def frame(name: str, data: bytes) -> can.Message:
            return can.Message(arbitration_id=db.get_message_by_name(name).frame_id, is_extended_id=False, data=data)
        self.queue += [frame("ACT1_Status", bytes([n, 1]) + bytes(6)),
                       frame("SIM_PlantAck", db.encode_message("SIM_PlantAck", {"SIM_PlantAckStep": n,
                                                                                 "SIM_PlantAckFrames": 1})),
                       frame("TCU_Status", bytes([n, 2]) + bytes(6)),
                       frame("SIM_TcuAck", db.encode_message("SIM_TcuAck", {"SIM_TcuAckStep": n,
                                                                             "SIM_TcuAckFrames": 2})),
                       frame("TCU_Diag", bytes([n]) + bytes(7))]

    def recv(self, timeout: float = 0.0) -> can.Message | None:
        return self.queue.pop(0) if self.queue else None


def test_the_recording_is_in_the_canonical_order_whatever_the_arrival_order():
    bus = ScriptedBus()
    frames, stats, _ = lockstep.run(db, bus, "vcan0", 0.02, lambda t: {"DRV_ThrottlePedal": 25.0, "DRV_Selector": "D"},
                                    lambda t: {"DRV_ThrottlePedal": 0.0, "DRV_Selector": "D"}, step_s=0.01)
    assert (stats.reordered, stats.uncounted) == (3, 0)  # each step's TCU_Diag came after SIM_TcuAck
    got = [(round(f.timestamp * 100), db.get_message_by_frame_id(f.arbitration_id).name, f.data[0]) for f in frames]
    per_step = ["SIM_Step", "DRV_Inputs", "TCU_Status", "TCU_Diag", "SIM_TcuAck", "ACT1_Status", "SIM_PlantAck"]
    assert [(k, name) for k, name, _ in got] == [(n, name) for n in range(3) for name in per_step]
    # Each step's frames are that step's (the first byte carries the step number).
    assert all(b == k for k, name, b in got if name in ("TCU_Status", "TCU_Diag", "ACT1_Status", "SIM_TcuAck"))


def test_frames_are_tagged_by_their_senders_acknowledgements():
    tagger = lockstep.Tagger(db)
    ids = {name: db.get_message_by_name(name).frame_id for name in
           ("SIM_TcuAck", "SIM_PlantAck", "TCU_Status", "ACT1_Status")}

    def ack(name: str, n: int, frames: int = 1) -> tuple[int, bool, bytes]:
        return ids[name], False, n.to_bytes(4, "little") + frames.to_bytes(2, "little")
    tagger.step = 0
    tagger.receive(ids["TCU_Status"], False, b"t0")
    tagger.receive(*ack("SIM_TcuAck", 0))
    tagger.receive(ids["TCU_Status"], False, b"t1")  # after the TCU's ack of 0: step 1's
    tagger.receive(0x7FF, False, b"u0")  # not in the DBC: the driver's side, the current step
    tagger.receive(ids["ACT1_Status"], False, b"p0")
    tagger.receive(*ack("SIM_PlantAck", 0))
    assert [d for _, _, d in tagger.take(0)] == [b"u0", b"t0", ack("SIM_TcuAck", 0)[2], b"p0", ack("SIM_PlantAck", 0)[2]]
    assert [d for _, _, d in tagger.take(1)] == [b"t1"]


def test_a_frame_after_its_senders_acknowledgement_belongs_to_the_acknowledged_step():
    # CI's seed 35: the TCU's SIM_TcuAck overtook its TCU_Status on vcan.
    tagger = lockstep.Tagger(db)
    status, tcu_ack = (db.get_message_by_name(n).frame_id for n in ("TCU_Status", "SIM_TcuAck"))
    tagger.receive(status, False, b"a0")
    tagger.receive(tcu_ack, False, (0).to_bytes(4, "little") + (2).to_bytes(2, "little"))
    assert not tagger.complete()  # one of the two frames counted is still to come
    tagger.receive(status, False, b"b0")
    assert tagger.complete() and tagger.late == 1
    tagger.receive(status, False, b"a1")  # counted by nothing yet: step 1's
    assert [d for _, _, d in tagger.take(0)][:2] == [b"a0", b"b0"]
    assert [d for _, _, d in tagger.take(1)] == [b"a1"]


def test_frames_no_acknowledgement_counted_are_reported():
    tagger = lockstep.Tagger(db)
    status, tcu_ack = (db.get_message_by_name(n).frame_id for n in ("TCU_Status", "SIM_TcuAck"))
    for data in (b"x", b"y", b"z"):
        tagger.receive(status, False, data)
    tagger.receive(tcu_ack, False, (0).to_bytes(4, "little") + (1).to_bytes(2, "little"))
    assert tagger.complete() and tagger.uncounted == 2


class _LoopbackBus:
    """A bus that hears its own frames, as python-can's udp_multicast does over loopback."""

    def __init__(self) -> None:
        self.queue: list[can.Message] = []

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.queue.append(msg)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        return self.queue.pop(0) if self.queue else None


def test_a_bus_that_hears_itself_drops_one_received_copy_per_frame_sent():
    db = load_db()
    ours = db.get_message_by_name("DRV_Inputs").frame_id
    theirs = db.get_message_by_name("ACT1_Status").frame_id
    raw = _LoopbackBus()
    bus = lockstep._WithoutEcho(raw)
    mine = can.Message(arbitration_id=ours, data=b"\x01", is_extended_id=False)
    bus.send(mine)
    bus.send(mine)
    # another node's frames: one with our bytes under its ID, one the same as ours
    raw.queue.append(can.Message(arbitration_id=theirs, data=b"\x01", is_extended_id=False))
    raw.queue.append(can.Message(arbitration_id=ours, data=b"\x01", is_extended_id=False))
    got = [bus.recv(timeout=0) for _ in range(3)]
    # both echoes dropped; the third frame like ours is owed nothing and comes through
    assert [(m.arbitration_id, bytes(m.data)) for m in got if m is not None] == [(theirs, b"\x01"), (ours, b"\x01")]
    assert got[2] is None


def test_acknowledgements_out_of_order_are_still_taken_by_step():
    # An impostor's SIM_TcuAck 5 before the TCU's 3: each is recorded in its own step.
    tagger = lockstep.Tagger(db)
    tcu_ack = db.get_message_by_name("SIM_TcuAck").frame_id
    five = (5).to_bytes(4, "little") + bytes(2)
    three = (3).to_bytes(4, "little") + bytes(2)
    tagger.receive(tcu_ack, False, five)
    tagger.receive(tcu_ack, False, three)
    assert tagger.take(2) == []
    assert tagger.take(3) == [(tcu_ack, False, three)]
    assert tagger.take(5) == [(tcu_ack, False, five)]


class DropsOneAck(ScriptedBus):
    """ScriptedBus that loses the TCU's acknowledgement of step 1 (a receive buffer overrun)."""

    def send(self, msg: can.Message) -> None:
        super().send(msg)
        ack = db.get_message_by_name("SIM_TcuAck").frame_id
        self.queue = [m for m in self.queue
                      if not (m.arbitration_id == ack and db.decode_message("SIM_TcuAck", m.data)["SIM_TcuAckStep"] == 1)]


@pytest.mark.parametrize("batch", [1, 4])
def test_a_lost_acknowledgement_is_an_error_in_a_batch_as_one_step_at_a_time(batch):
    # In a batch the driver waits only for the acknowledgements of the last step: the one
    # of step 1 that never came must still fail the run, not shift step 2's frames into step 1.
    with pytest.raises(lockstep.LockstepError, match="never reached us|no SIM_TcuAck for step 1"):
        lockstep.run(db, DropsOneAck(), "vcan0", 0.03, lambda t: {"DRV_ThrottlePedal": 25.0, "DRV_Selector": "D"},
                     lambda t: {"DRV_ThrottlePedal": 0.0, "DRV_Selector": "D"}, step_s=0.01, ack_timeout=0.2,
                     batch=batch)


def test_a_skipped_acknowledgement_counts_as_lost():
    tagger = lockstep.Tagger(db)
    tcu_ack = db.get_message_by_name("SIM_TcuAck").frame_id
    for n in (0, 2):
        tagger.receive(tcu_ack, False, n.to_bytes(4, "little") + bytes(2))
    assert tagger.lost == 1


class _SocketVirtualBus:
    """python-can's virtual bus that claims an OS socket (as SocketCAN's or udp_multicast's)."""

    def __init__(self, channel: str) -> None:
        import socket
        self._bus = can.Bus(interface="virtual", channel=channel)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def fileno(self) -> int:
        return self._sock.fileno()

    def __getattr__(self, name: str):
        return getattr(self._bus, name)

    def shutdown(self) -> None:
        self._bus.shutdown()
        self._sock.close()


def test_a_driver_that_cannot_pin_itself_runs_one_step_at_a_time(monkeypatch):
    import io
    import os

    def refuse(pid, cpus):
        raise OSError(22, "Invalid argument")
    monkeypatch.setattr(os, "sched_setaffinity", refuse)
    nodes = [FakeNode("ls-nopin", "Tcu", "TCU_Status", "SIM_TcuAck", "SIM_TcuAckStep"),
             FakeNode("ls-nopin", "Plant", "DCT_Status", "SIM_PlantAck", "SIM_PlantAckStep")]
    for n in nodes:
        n.start()
    bus = _SocketVirtualBus("ls-nopin")
    said = io.StringIO()
    try:
        frames, _, _ = lockstep.run(db, bus, "ls-nopin", 0.05, lambda t: {"DRV_ThrottlePedal": 25.0, "DRV_Selector": "D"},
                                    lambda t: {"DRV_ThrottlePedal": 0.0, "DRV_Selector": "D"}, step_s=0.01,
                                    progress=said, batch=4)
    finally:
        bus.shutdown()
        for n in nodes:
            n.close()
    assert "one step at a time (--batch 1)" in said.getvalue()
    assert len(frames) == 36
