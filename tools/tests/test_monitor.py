"""dct-monitor's view, fed with frames encoded from the DBC: no bus, no terminal."""

from __future__ import annotations

import pytest

from dct_tools import load_db
from dct_tools.monitor import View


@pytest.fixture(scope="module")
def db():
    return load_db()


def _status(db, gear: int, target: int, phase: int) -> tuple[int, bytes]:
    m = db.get_message_by_name("TCU_Status")
    values = {s.name: 0 for s in m.signals}
    values.update(TCU_GearActual=gear, TCU_GearTarget=target, TCU_ShiftPhase=phase)
    return m.frame_id, m.encode(values)


def test_a_shift_is_listed_with_each_phases_duration(db):
    v = View(db)
    t = 0.0
    # Idle, then Fill 100 ms, Torque 200, Inertia 600, End 300, Idle in 2nd: one TCU_Status per 10 ms.
    plan = [(1, 1, 0, 50), (1, 2, 1, 10), (1, 2, 2, 20), (1, 2, 3, 60), (2, 2, 4, 30), (2, 2, 0, 10)]
    for gear, target, phase, n in plan:
        for _ in range(n):
            v.feed(t, *_status(db, gear, target, phase))
            t += 0.01
    lines = v.render(t)
    assert "gear actual 2  target 2  phase Idle" in lines[1]
    shifts = [line for line in lines if "->" in line]
    assert len(shifts) == 1
    assert shifts[0].strip() == "0.50 s  1 -> 2: Fill 100 ms, Torque 200 ms, Inertia 600 ms, End 300 ms"


def test_a_message_that_stops_is_flagged_late_and_one_on_time_is_not(db):
    v = View(db)
    st = db.get_message_by_name("TCU_Status")
    diag = db.get_message_by_name("TCU_Diag")
    for k in range(20):
        v.feed(k * 0.01, *_status(db, 1, 1, 0))
    for k in range(3):
        v.feed(k * 0.1, diag.frame_id, diag.encode({s.name: 0 for s in diag.signals}))
    now = 0.3
    assert not v.late("TCU_Diag", now)
    assert v.late("TCU_Status", now)  # its last frame 11 cycles ago
    assert v.late("DCT_Status", now)  # never seen
    table = {line.split()[0]: line for line in v.render(now) if line.split() and line.split()[0] in ("TCU_Status", "TCU_Diag")}
    assert table["TCU_Status"].endswith("LATE") and not table["TCU_Diag"].endswith("LATE")
    assert f"{st.cycle_time:6d}" in table["TCU_Status"]


def test_forces_are_drawn_as_sparklines(db):
    v = View(db)
    act = db.get_message_by_name("ACT1_Status")
    for force in (0.0, 1500.0, 3000.0):
        values = {s.name: 0 for s in act.signals}
        values["ACT1_NormalForce"] = force
        v.feed(0.0, act.frame_id, act.encode(values))
        v.sample()
    line = next(line for line in v.render(0.0) if line.strip().startswith("actual") and "3000 N" in line)
    assert line.endswith(" ▄█")


def test_unknown_ids_are_counted_not_fatal(db):
    v = View(db)
    v.feed(0.0, 0x7AB, b"\x00")
    assert v.unknown == 1
