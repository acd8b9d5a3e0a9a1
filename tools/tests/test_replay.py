"""dct-replay: the frame timeline (fake clock), E2E, the BCM frame list, and whole runs on python-can's virtual bus."""

from __future__ import annotations

import threading
import time

import can
import pytest

from dct_tools import candump, drive, e2e, load_db, replay, scenario


@pytest.fixture(scope="module")
def db():
    return load_db()


class FakeClock:
    def __init__(self) -> None:
        self.now = 50.0

    def clock(self) -> float:
        return self.now

    def sleep(self, dt: float) -> None:
        self.now += dt


SC = """\
name: t
duration: 3
events:
  - {at: 0.5, selector: D}
  - {at: 1.0, throttle: {to: 50, over: 1.0}}
  - {at: 1.5, shift: Up}
  - {at: 2.0, grade: 8, brake: 12.5}
"""


def decode(db, datas):
    return [db.decode_message("DRV_Inputs", bytes(d), decode_choices=True) for d in datas]


def test_timeline_counters_and_crc(db):
    sc = scenario.loads(SC, "t.yaml", db)
    fc, stats, sent = FakeClock(), drive.Stats(), []

    class Bus:
        def send(self, msg):
            sent.append((fc.now, bytes(msg.data)))

    sender = drive.E2ESender(Bus(), db, stats)
    replay.play(sc, db, sender.send, stats, 0.002, drive._Stop(), clock=fc.clock, sleep=fc.sleep)
    # 3 s at the DBC's 10 ms cycle: slots 0..299, then the final frame.
    assert len(sent) == 301 and stats.sent == 301 and stats.late == 0
    times = [t - sent[0][0] for t, _ in sent[:-1]]
    assert times[100] == pytest.approx(1.0) and times[299] == pytest.approx(2.99)
    assert all(e2e.check(db, "DRV_Inputs", d) for _, d in sent)
    v = decode(db, [d for _, d in sent])
    assert [x["DRV_Inputs_AliveCounter"] for x in v[:32]] == list(range(15)) * 2 + [0, 1]
    assert all(v[k]["DRV_Inputs_AliveCounter"] == e2e.next_counter(v[k - 1]["DRV_Inputs_AliveCounter"]) for k in range(1, 301))
    assert str(v[49]["DRV_Selector"]) == "P" and str(v[50]["DRV_Selector"]) == "D"
    thr = [x["DRV_ThrottlePedal"] for x in v]
    assert thr[100] == 0 and thr[125] == pytest.approx(12.5) and thr[150] == pytest.approx(25.0) and thr[200] == pytest.approx(50.0)
    req = [str(x["DRV_ShiftRequest"]) for x in v]
    assert req[149] == "None" and req[150:160] == ["Up"] * 10 and req[160] == "None"  # held 100 ms
    assert v[199]["DRV_RoadGrade"] == 0 and v[200]["DRV_RoadGrade"] == pytest.approx(8.0) and v[200]["DRV_BrakePedal"] == pytest.approx(12.5)
    # The final frame: foot off the throttle, no request, the rest as at the end.
    assert thr[-1] == 0 and req[-1] == "None" and v[-1]["DRV_RoadGrade"] == pytest.approx(8.0)


def test_bcm_frame_list_has_one_frame_per_counter(db):
    helper = drive.E2ESender(None, db, drive.Stats())
    sc = scenario.loads(SC, "t.yaml", db)
    drv_id = db.get_message_by_name("DRV_Inputs").frame_id
    raw = replay.bcm_frames(helper, drv_id, sc.signals(1.5))
    assert len(raw) == 15 * 16
    datas = [raw[16 * i + 8:16 * i + 16] for i in range(15)]
    assert all(raw[16 * i:16 * i + 4] == drv_id.to_bytes(4, "little") and raw[16 * i + 4] == 8 for i in range(15))
    assert all(e2e.check(db, "DRV_Inputs", d) for d in datas)
    v = decode(db, datas)
    assert [x["DRV_Inputs_AliveCounter"] for x in v] == list(range(15))
    assert all(x["DRV_ThrottlePedal"] == pytest.approx(25.0) and str(x["DRV_ShiftRequest"]) == "Up" for x in v)


class FakeTcu(threading.Thread):
    """A TCU stand-in on the virtual bus: TCU_Status every 10 ms, Gear1 once DRV_Selector is D.

    ``fault_until``: TCU_FaultActive=1 until this many DRV_Inputs frames were seen (as a
    real TCU that started before the driver reports it lost).
    """

    def __init__(self, db, channel: str, fault_until: int = 0) -> None:
        super().__init__(daemon=True)
        self.db, self.fault_until = db, fault_until
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.stop = threading.Event()

    def run(self) -> None:
        st = self.db.get_message_by_name("TCU_Status")
        gear, seen = 0, 0
        nxt = time.monotonic()
        while not self.stop.is_set():
            while (m := self.bus.recv(timeout=0)) is not None:
                if m.arbitration_id == self.db.get_message_by_name("DRV_Inputs").frame_id:
                    seen += 1
                    gear = 1 if str(self.db.decode_message("DRV_Inputs", m.data, decode_choices=True)["DRV_Selector"]) == "D" else 0
            values = {s.name: 0 for s in st.signals}
            values.update(TCU_GearActual=gear, TCU_GearTarget=gear, TCU_FaultActive=int(seen < self.fault_until))
            self.bus.send(can.Message(arbitration_id=st.frame_id, is_extended_id=False, data=st.encode(values)))
            nxt += 0.01
            time.sleep(max(0.0, nxt - time.monotonic()))
        self.bus.shutdown()


def write(tmp_path, text, name="s.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


SHORT = """\
name: short
duration: 1.0
events:
  - {at: 0.2, selector: D}
  - {at: 0.4, throttle: 30}
expect:
  no_tcu_fault: true
  gear_reached: {gear: %d, before: 0.8}
"""


@pytest.mark.parametrize("gear, status", [(1, 0), (2, 1)])
def test_main_on_virtual_bus_pass_and_fail(tmp_path, capsys, db, gear, status):
    channel = f"replay-{gear}"
    tcu = FakeTcu(db, channel)
    tcu.start()
    log = tmp_path / "bus.log"
    try:
        rc = replay.main([write(tmp_path, SHORT % gear), "--interface", "virtual", "--channel", channel, "--log", str(log)])
    finally:
        tcu.stop.set()
        tcu.join()
    out = capsys.readouterr()
    assert rc == status, out
    assert f"1/2 expectations passed" in out.out if status else "2/2 expectations passed" in out.out
    assert ("FAIL gear Gear2 reached before t = 0.8 s: never reached" in out.out) == bool(status)
    assert "t   0.0/1 s  P" in out.err  # the progress line (not a tty: one line per second)
    frames, stats = candump.read_log(log)
    assert not stats.bad
    drv = [f for f in frames if f.arbitration_id == db.get_message_by_name("DRV_Inputs").frame_id]
    # 1 s at 10 ms (+ the final frame); a loaded machine skips slots, but every frame sent is recorded.
    assert 30 <= len(drv) <= 101 and f"{len(drv)} DRV_Inputs frames sent" in out.out
    bad = [f for f in drv if not e2e.check(db, "DRV_Inputs", f.data)]
    assert not bad, f"DRV_Inputs frames failing E2E: {bad[:3]}"
    assert any(f.arbitration_id == db.get_message_by_name("TCU_Status").frame_id for f in frames)  # the fake TCU's frames are recorded too
    # The log is in time order, as candump's (both senders' frames, each stamped in its own thread).
    back = [(a.timestamp, b.timestamp) for a, b in zip(frames, frames[1:]) if b.timestamp < a.timestamp]
    assert not back, f"the log goes back in time: {back[:3]}"


def test_wait_tcu_lead_in_is_not_part_of_the_run(tmp_path, capsys, db):
    channel = "replay-lead"
    tcu = FakeTcu(db, channel, fault_until=30)  # faulty for the first 300 ms of driver frames
    tcu.start()
    log = tmp_path / "bus.log"
    text = SHORT % 1
    try:
        rc = replay.main([write(tmp_path, text), "--interface", "virtual", "--channel", channel, "--log", str(log), "--wait-tcu", "5"])
    finally:
        tcu.stop.set()
        tcu.join()
    out = capsys.readouterr()
    assert rc == 0, out
    frames, _ = candump.read_log(log)
    drv = decode(db, [f.data for f in frames if f.arbitration_id == db.get_message_by_name("DRV_Inputs").frame_id])
    # The log starts at the scenario's t = 0: at most 101 frames, not the ~30 lead-in frames before them.
    assert 30 <= len(drv) <= 101 and f"{len(drv)} DRV_Inputs frames sent" in out.out
    assert str(drv[0]["DRV_Selector"]) == "P" and str(drv[-2]["DRV_Selector"]) == "D"
    # The alive counter runs on from the lead-in without a jump.
    ctr = [x["DRV_Inputs_AliveCounter"] for x in drv]
    assert all(b == e2e.next_counter(a) for a, b in zip(ctr, ctr[1:]))
    assert ctr[0] != 0


def test_wait_tcu_times_out_without_a_tcu(tmp_path, capsys):
    rc = replay.main([write(tmp_path, SHORT % 1), "--interface", "virtual", "--channel", "replay-none", "--wait-tcu", "0.2"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and err[-1] == "dct-replay: no fault-free TCU_Status on replay-none within --wait-tcu 0.2 s"


def test_bad_scenario_is_one_line_and_status_2(tmp_path, capsys):
    path = write(tmp_path, "name: x\nduration: 2\nevents:\n  - {at: 1, brake: lots}\n")
    assert replay.main([path, "--interface", "virtual"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"dct-replay: {path}:4: events[0].brake: expected a number 0..100, got 'lots'"]


def test_bad_usage(tmp_path, capsys):
    path = write(tmp_path, SHORT % 1)
    assert replay.main([path, "--interface", "virtual", "--sender", "bcm"]) == 2
    assert capsys.readouterr().err.strip() == "dct-replay: --sender bcm needs --interface socketcan, not virtual"
    assert replay.main([path, "--interface", "no-such-interface"]) == 2
    assert capsys.readouterr().err.startswith("dct-replay: cannot open no-such-interface channel vcan0")
    with pytest.raises(SystemExit) as exc:
        replay.main([])
    assert exc.value.code == 2
    assert replay.main([path, "--check"]) == 0


def test_real_time_starts_at_the_replay_start_not_at_the_first_frame(db):
    # BCM slots keep the lead-in's timer phase: here they fall 7 ms after each
    # 10 ms mark of the replay's start (100.0), so the first frame of the scenario is
    # at 100.007 s. t = 0 is the start, not that frame: a value set at 4 s, which goes
    # out in the slot at 104.007 s, is then at t = 4.007 s, never before 4 s.
    msg = db.get_message_by_name(replay.MESSAGE)
    drv = [candump.Frame(100.007 + 0.01 * k - 0.5, "vcan0", msg.frame_id, False, bytes(8)) for k in range(600)]
    st = db.get_message_by_name("TCU_Status").frame_id
    other = [candump.Frame(99.99, "vcan0", st, False, bytes(8)), candump.Frame(100.003, "vcan0", st, False, bytes(8))]
    frames = sorted(drv + other, key=lambda f: f.timestamp)
    window, t0 = replay.evaluation_window(db, frames, start_wall=100.0)
    assert t0 == 100.0
    assert all(f.timestamp >= 100.0 for f in window)
    assert any(f.timestamp == 100.003 for f in window)  # another node's frame before our first one
    assert min(f.timestamp for f in window if f.arbitration_id == msg.frame_id) == pytest.approx(100.007)
    # Without a start (lockstep, a log): the first DRV_Inputs frame.
    _, t0 = replay.evaluation_window(db, [f for f in frames if f.timestamp >= 100.0])
    assert t0 == pytest.approx(100.007)
