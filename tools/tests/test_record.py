"""dct-record: what goes over a python-can bus comes out as a candump log that our
candump reader (and candump's own format) reads back frame for frame."""

from __future__ import annotations

import threading
import time

import can

from dct_tools import candump, record


def test_every_frame_sent_is_recorded_in_candump_format(tmp_path):
    out = tmp_path / "bus.log"
    channel = "dct-record-test"
    rc: list[int] = []
    t = threading.Thread(target=lambda: rc.append(record.main(
        ["--interface", "virtual", "--channel", channel, "--out", str(out), "--label", "vbus", "--duration", "1.5"])))
    t.start()
    time.sleep(0.3)  # the recorder's bus open
    sent = [
        can.Message(arbitration_id=0x1A5, data=bytes([1, 2, 3]), is_extended_id=False),
        can.Message(arbitration_id=0x18DAF110, data=bytes(range(8)), is_extended_id=True),
        can.Message(arbitration_id=0x7FF, data=b"", is_extended_id=False),
    ]
    before = time.time()
    with can.Bus(interface="virtual", channel=channel) as bus:
        for m in sent:
            bus.send(m)
    t.join(timeout=5)
    assert rc == [0]
    frames, stats = candump.read_log(out)
    assert not stats.bad and stats.frames == 3
    assert [(f.arbitration_id, f.is_extended, f.data) for f in frames] == [
        (m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in sent]
    assert {f.channel for f in frames} == {"vbus"}
    # Stamped on receipt with the wall clock, as candump does.
    assert all(before - 0.1 <= f.timestamp <= time.time() for f in frames)
    assert out.read_text().splitlines()[1].endswith(" vbus 18DAF110#0001020304050607")


def test_a_label_with_a_space_is_refused(tmp_path, capsys):
    assert record.main(["--interface", "virtual", "--channel", "x", "--out", str(tmp_path / "l"), "--label", "a b"]) == 2
    assert "--label must be one word" in capsys.readouterr().err
