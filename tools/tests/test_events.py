"""The reader of the node binaries' events files."""
import json

import pytest

from dct_tools import events


def test_reads_events_and_selects_by_kind_and_field(tmp_path):
    p = tmp_path / "tcu.events"
    rows = [
        {"node": "tcu", "t": 0.525, "wall": 1700000000.5, "event": "LossDetected", "message": "DRV_Inputs",
         "timeout_ms": 25.0, "reaction": "no throttle, no new shift"},
        {"node": "tcu", "t": 0.525, "wall": 1700000000.5, "event": "DtcRaised", "code": 49472, "occurrences": 1,
         "detail": "DRV_Inputs lost"},
        {"node": "tcu", "t": 0.6, "wall": 1700000000.6, "event": "LossDetected", "message": "ENG_Status",
         "timeout_ms": 25.0, "reaction": "both clutches open"},
    ]
    # A node killed mid-write leaves a last line cut short: skipped, not an error.
    p.write_text("".join(json.dumps(r) + "\n" for r in rows) + '{"node": "tcu", "t": 0.7, "wa')
    ev = events.read(p)
    assert len(ev) == 3
    lost = events.select(ev, "LossDetected", message="DRV_Inputs")
    assert [e["wall"] for e in lost] == [1700000000.5]
    assert [e["code"] for e in events.select(ev, "DtcRaised")] == [49472]


def test_a_bad_line_in_the_middle_names_file_and_line(tmp_path):
    p = tmp_path / "x.events"
    p.write_text('{"event": "LinkEstablished", "wall": 1.0, "message": "TCU_ClutchCmd"}\nnot json\n'
                 '{"event": "LinkEstablished", "wall": 2.0, "message": "TCU_GearCmd"}\n')
    with pytest.raises(events.EventsError, match=r"x.events:2:"):
        events.read(p)
