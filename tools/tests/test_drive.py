"""dct-drive without a bus: a fake clock and a recording bus make the timing deterministic."""

from __future__ import annotations

import pytest

from dct_tools import drive, e2e, load_db


class FakeClock:
    """monotonic()/sleep() pair; sleep overshoots by ``late`` to exercise the lateness stats."""

    def __init__(self, late: float = 0.0) -> None:
        self.now = 100.0
        self.late = late

    def clock(self) -> float:
        return self.now

    def sleep(self, dt: float) -> None:
        self.now += dt + self.late


class RecordingBus:
    def __init__(self) -> None:
        self.sent = []

    def send(self, msg) -> None:
        self.sent.append(msg)


@pytest.fixture(scope="module")
def db():
    return load_db()


def decode(db, msgs):
    return [db.decode_message("DRV_Inputs", bytes(m.data), decode_choices=True) for m in msgs]


def test_timeline_counter_and_final_frame(db):
    fc, bus = FakeClock(), RecordingBus()
    plan = drive.Plan(selector="D", throttle=30.0, brake=5.0)
    stats = drive.run(bus, db, plan, duration=1.5, late_s=0.002, clock=fc.clock, sleep=fc.sleep)
    assert stats.sent == 151 and stats.late == 0 and stats.send_errors == 0
    drv = db.get_message_by_name("DRV_Inputs")
    assert all(m.arbitration_id == drv.frame_id and m.is_extended_id == drv.is_extended_frame for m in bus.sent)
    assert all(e2e.check(db, "DRV_Inputs", bytes(m.data)) for m in bus.sent)
    vals = decode(db, bus.sent)
    counters = [v["DRV_Inputs_AliveCounter"] for v in vals]
    assert counters[:16] == list(range(15)) + [0]
    assert str(vals[49]["DRV_Selector"]) == "P" and str(vals[50]["DRV_Selector"]) == "D"
    assert vals[99]["DRV_ThrottlePedal"] == 0 and vals[100]["DRV_ThrottlePedal"] == pytest.approx(30.0)
    assert all(v["DRV_BrakePedal"] == pytest.approx(5.0) for v in vals)
    assert vals[-2]["DRV_ThrottlePedal"] == pytest.approx(30.0) and vals[-1]["DRV_ThrottlePedal"] == 0


def test_lateness_and_skipped_slots(db):
    fc, bus = FakeClock(late=0.003), RecordingBus()
    stats = drive.run(bus, db, drive.Plan(), duration=0.1, late_s=0.002, clock=fc.clock, sleep=fc.sleep)
    assert stats.late >= 9 and stats.max_late == pytest.approx(0.003)
    fc, bus = FakeClock(late=0.025), RecordingBus()
    stats = drive.run(bus, db, drive.Plan(), duration=0.5, late_s=0.002, clock=fc.clock, sleep=fc.sleep)
    assert stats.skipped > 0  # woke more than a period late: slots dropped, no burst
    times = []
    fc2 = FakeClock(late=0.025)

    class TimedBus(RecordingBus):
        def send(self, msg):
            times.append(fc2.now)

    drive.run(TimedBus(), db, drive.Plan(), duration=0.5, late_s=0.002, clock=fc2.clock, sleep=fc2.sleep)
    gaps = [b - a for a, b in zip(times, times[1:-1])]
    assert min(gaps) >= 0.010 - 1e-9


def test_stop_request_sends_final_frame(db):
    fc, bus = FakeClock(), RecordingBus()
    stop = drive._Stop()

    class StoppingBus(RecordingBus):
        def send(self, msg):
            super().send(msg)
            if len(self.sent) == 120:
                stop.requested = True

    bus = StoppingBus()
    stats = drive.run(bus, db, drive.Plan(throttle=40.0), duration=8.0, late_s=0.002, stop=stop, clock=fc.clock, sleep=fc.sleep)
    assert stats.sent == 121
    assert decode(db, bus.sent)[-1]["DRV_ThrottlePedal"] == 0


def test_paddle_held_for_hold_time():
    plan = drive.Plan(selector="M", paddles=(drive.Paddle("Up", 2.0),), paddle_hold=0.1)
    assert plan.signals(1.99)["DRV_ShiftRequest"] == "None"
    assert plan.signals(2.05)["DRV_ShiftRequest"] == "Up"
    assert plan.signals(2.10)["DRV_ShiftRequest"] == "None"


def test_paddles_closer_than_two_cycles_of_none_are_refused_before_the_bus_opens(capsys):
    """Up at 2.0 s held 0.1 s is released at 2.1 s; the TCU needs frames of None at 2.10
    and 2.11, so a second request may start at 2.12 s and no earlier."""
    assert drive.paddle_spacing_error((drive.Paddle("Up", 2.0), drive.Paddle("Up", 2.12)), 0.1, 0.01) is None
    err = drive.paddle_spacing_error((drive.Paddle("Up", 2.11), drive.Paddle("Down", 2.0)), 0.1, 0.01)
    assert err is not None and "--paddle up@2.11" in err and "down@2 is released at 2.1 s" in err
    plan = drive.Plan(selector="M", paddles=(drive.Paddle("Up", 2.0), drive.Paddle("Up", 2.11)), paddle_hold=0.1)
    # what the refused spacing would send: one frame of None, a request the TCU does not see
    assert [plan.signals(t / 100)["DRV_ShiftRequest"] for t in (209, 210, 211)] == ["Up", "None", "Up"]
    with pytest.raises(SystemExit) as exc:
        drive.main(["--interface", "no-such-interface", "--selector", "M", "--paddle", "up@2", "--paddle", "up@2.11"])
    assert exc.value.code == 2
    assert "less than two cycles (20 ms) after --paddle up@2 is released at 2.1 s" in capsys.readouterr().err


def test_unopenable_interface_is_one_line_error(capsys):
    assert drive.main(["--interface", "no-such-interface", "--duration", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dct-drive: cannot open no-such-interface channel vcan0")


@pytest.mark.parametrize("argv", [["--throttle", "120"], ["--selector", "X"], ["--paddle", "sideways@1"],
                                  ["--paddle", "up@-0.05"], ["--paddle", "up@nan"], ["--paddle", "down@inf"]])
def test_bad_arguments(argv):
    with pytest.raises(SystemExit) as exc:
        drive.main(argv)
    assert exc.value.code == 2


def test_virtual_interface_smoke(db):
    """The real main() over python-can's in-process virtual bus."""
    assert drive.main(["--interface", "virtual", "--channel", "dct-test", "--duration", "0.05"]) == 0


def test_a_drive_protected_by_autosar_e2e_sends_the_same_frames(db):
    """--e2e autosar-e2e: the third-party package sets counter and CRC. Its frames of a
    1.5 s drive (151, the counter wrapping ten times) are byte for byte ours, and its own
    check accepts each."""
    from e2e.p01 import E2E_P01_DATAID_BOTH, e2e_p01_check

    frames = {}
    for protect in ("own", "autosar-e2e"):
        fc, bus = FakeClock(), RecordingBus()
        plan = drive.Plan(selector="D", throttle=30.0, brake=5.0)
        stats = drive.run(bus, db, plan, duration=1.5, late_s=0.002, clock=fc.clock, sleep=fc.sleep, protect=protect)
        assert stats.sent == 151 and stats.send_errors == 0
        frames[protect] = [bytes(m.data) for m in bus.sent]
    assert frames["autosar-e2e"] == frames["own"]
    did = e2e.data_id(db.get_message_by_name("DRV_Inputs"))
    assert all(e2e_p01_check(bytearray(f), did, data_id_mode=E2E_P01_DATAID_BOTH) for f in frames["autosar-e2e"])
    counters = [f[1] & 0x0F for f in frames["autosar-e2e"]]
    assert counters[:16] == list(range(15)) + [0]


def test_e2e_option_lists_both_implementations():
    with pytest.raises(SystemExit):
        drive.build_parser().parse_args(["--e2e", "mine"])
    assert drive.build_parser().parse_args(["--e2e", "autosar-e2e"]).e2e == "autosar-e2e"
