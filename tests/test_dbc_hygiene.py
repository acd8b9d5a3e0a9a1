"""dbc/dct.dbc hygiene: the single CAN matrix must be complete enough for both code generators.

Why: Rust types (dbc-codegen) and the Python tools (cantools) are generated
from this one file, and the checkers read cycle times, choices and E2E
attributes from it.  A missing attribute or comment is caught here, not on the bus.
"""

from __future__ import annotations

import logging
import re
import subprocess
import sys
import warnings

import cantools
import pytest

from dct_tools import dbc_path, e2e

BINDING_MESSAGES = ["DRV_Inputs", "TCU_ClutchCmd", "TCU_GearCmd", "TCU_Status", "ACT1_Status", "ACT2_Status",
                    "ENG_Status", "DCT_Status", "DCT_Torque"]
BINDING_SIGNALS = [
    "DRV_ThrottlePedal", "DRV_BrakePedal", "DRV_Selector", "DRV_ShiftRequest",
    "TCU_C1_Mode", "TCU_C2_Mode", "TCU_C1_ForceTarget", "TCU_C2_ForceTarget", "TCU_OddGearTarget", "TCU_EvenGearTarget",
    "TCU_GearActual", "TCU_GearTarget", "TCU_ShiftPhase", "TCU_FaultActive",
    *[f"ACT{n}_{s}" for n in (1, 2) for s in ("MotorAngle", "MotorCurrent", "MotorSpeed", "NormalForce")],
    "ENG_Speed", "ENG_Torque",
    "DCT_InputSpeed1", "DCT_InputSpeed2", "DCT_OutputSpeed", "DCT_VehicleSpeed", "DCT_OutputTorque",
    "DCT_OddGearEngaged", "DCT_EvenGearEngaged",
]
# Enumerations the code matches on: they must have VAL_ tables.
CHOICE_SIGNALS = ["DRV_Selector", "DRV_ShiftRequest", "TCU_C1_Mode", "TCU_C2_Mode", "TCU_OddGearTarget",
                  "TCU_EvenGearTarget", "TCU_GearActual", "TCU_GearTarget", "TCU_ShiftPhase",
                  "DCT_OddGearEngaged", "DCT_EvenGearEngaged"]
# Unitless signals that are none of choice/counter/checksum/flag, each with the reason.
# Signals allowed without a unit although they are no choice, counter, checksum or flag
# (none today: TCU_ActiveDtc has a VAL_ table of its codes).
# The CANdb++ (Vector) template's GenMsgSendType list: a Vector interaction layer reads
# the index, so the list must be this one (IfActive is 7, NoMsgSendType 8).
STANDARD_SEND_TYPES = ["Cyclic", "not_used", "not_used", "not_used", "not_used", "not_used", "not_used",
                       "IfActive", "NoMsgSendType"]
# The value a node sends before it has computed anything (GenSigStartValue), where it
# is a choice: what an interaction layer starts with must be the passive state.
SAFE_START_CHOICES = {
    "SIM_StepNode": "None",
    "DRV_Selector": "P",
    "DRV_ShiftRequest": "None",
    "TCU_C1_Mode": "Open", "TCU_C2_Mode": "Open",
    "TCU_OddGearTarget": "None", "TCU_EvenGearTarget": "None",
    "TCU_GearActual": "None", "TCU_GearTarget": "None",
    "TCU_ShiftPhase": "Idle", "TCU_ShiftRefused": "None", "TCU_ActiveDtc": "None",
    "DCT_OddGearEngaged": "None", "DCT_EvenGearEngaged": "None",
}
# Scaled start values (physical): no throttle, no braking request, no torque cut.
SAFE_START_VALUES = {
    "DRV_ThrottlePedal": 0.0,
    "DRV_BrakePedal": 0.0,
    "TCU_C1_ForceTarget": 0.0, "TCU_C2_ForceTarget": 0.0,
    # 400 Nm is "no limit" (the plant applies limits below 400 only): raw 0 would be a
    # full torque cut from the first frame.
    "TCU_EngineTorqueLimit": 400.0,
}
# Enums whose receivers must tell "not available" from a real value: SNA is all bits set.
SNA_SIGNALS = ["DRV_Selector", "TCU_OddGearTarget", "TCU_EvenGearTarget", "TCU_GearActual", "TCU_GearTarget"]
# One name per gear in every gear table.
GEAR_NAMES = {0: "None", **{g: f"Gear{g}" for g in range(1, 7)}, 7: "Reverse", 15: "SNA"}
UNITLESS_OK: dict[str, str] = {
    "SIM_StepNumber": "a step count (virtual time is the step number times SIM_StepSize)",
    "SIM_TcuAckStep": "the step number acknowledged",
    "SIM_PlantAckStep": "the step number acknowledged",
    "SIM_StepDriverFrames": "a frame count",
    "SIM_TcuAckFrames": "a frame count",
    "SIM_PlantAckFrames": "a frame count",
}


@pytest.fixture(scope="module")
def loaded():
    """(db, warnings, log records) of a strict load."""
    handler_records: list[logging.LogRecord] = []

    class Collect(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            handler_records.append(record)

    handler = Collect(level=logging.WARNING)
    logger = logging.getLogger("cantools")
    logger.addHandler(handler)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            db = cantools.database.load_file(str(dbc_path()), database_format="dbc", strict=True)
    finally:
        logger.removeHandler(handler)
    return db, caught, handler_records


@pytest.fixture(scope="module")
def db(loaded):
    return loaded[0]


def all_signals(db):
    return [(m, s) for m in db.messages for s in m.signals]


def test_strict_load_without_warnings(loaded):
    _, caught, records = loaded
    assert [str(w.message) for w in caught] == []
    assert [r.getMessage() for r in records] == []


def test_cycle_time_and_send_type(db):
    for m in db.messages:
        attrs = m.dbc.attributes
        assert "GenMsgCycleTime" in attrs, f"{m.name}: no GenMsgCycleTime"
        assert "GenMsgSendType" in attrs, f"{m.name}: no GenMsgSendType"
        send_type = m.dbc.attributes["GenMsgSendType"]
        if send_type.definition.choices[send_type.value] == "Cyclic":
            assert m.cycle_time and m.cycle_time > 0, f"{m.name}: cyclic without a cycle time"


def test_send_types_are_the_standard_list(db):
    definition = db.dbc.attribute_definitions["GenMsgSendType"]
    assert definition.type_name == "ENUM"
    assert list(definition.choices) == STANDARD_SEND_TYPES
    assert definition.default_value == "NoMsgSendType"
    for m in db.messages:
        name = STANDARD_SEND_TYPES[m.dbc.attributes["GenMsgSendType"].value]
        # The lockstep frames and the diagnostic (ISO-TP) frames are sent when their
        # sender triggers them (no message send type of their own); every other message
        # is cyclic.
        want = "NoMsgSendType" if m.name.startswith(("SIM_", "DIAG_")) else "Cyclic"
        assert name == want, f"{m.name}: {name}"
        assert (m.cycle_time or 0) > 0 if want == "Cyclic" else not m.cycle_time, m.name


def test_every_signal_has_a_start_value_in_range(db):
    bad = []
    for m, s in all_signals(db):
        raw = s.raw_initial
        if raw is None:
            bad.append(f"{m.name}.{s.name}: no GenSigStartValue")
            continue
        lo_bits = -(1 << (s.length - 1)) if s.is_signed else 0
        hi_bits = (1 << (s.length - 1)) - 1 if s.is_signed else (1 << s.length) - 1
        phys = raw * s.scale + s.offset
        if raw != int(raw) or not lo_bits <= raw <= hi_bits:
            bad.append(f"{s.name}: start value raw {raw} is no {s.length}-bit raw value")
        elif not s.minimum - 1e-9 <= phys <= s.maximum + 1e-9:
            bad.append(f"{s.name}: start value {phys:g} outside [{s.minimum:g}|{s.maximum:g}]")
    assert bad == []


def test_start_values_are_the_safe_ones(db):
    sigs = {s.name: s for _, s in all_signals(db)}
    got = {n: str(sigs[n].choices[sigs[n].raw_initial]) for n in SAFE_START_CHOICES}
    assert got == SAFE_START_CHOICES
    # cantools scales the raw GenSigStartValue into `initial`, as Vector's IL does.
    got_phys = {n: sigs[n].raw_initial * sigs[n].scale + sigs[n].offset for n in SAFE_START_VALUES}
    assert got_phys == pytest.approx(SAFE_START_VALUES)
    assert [sigs[n].initial for n in SAFE_START_VALUES] == pytest.approx(list(SAFE_START_VALUES.values()))
    assert sigs["TCU_EngineTorqueLimit"].raw_initial == 4000


def test_sna_values(db):
    sigs = {s.name: s for _, s in all_signals(db)}
    for name in SNA_SIGNALS:
        s = sigs[name]
        assert s.choices.get((1 << s.length) - 1) == "SNA", f"{name}: no SNA at {(1 << s.length) - 1}"
    for s in sigs.values():
        for value, label in (s.choices or {}).items():
            if label == "SNA":
                # All bits set, outside the range of real values, and said what a receiver does.
                assert value == (1 << s.length) - 1 and value > s.maximum, s.name
                assert "SNA" in s.comment, f"{s.name}: the comment does not say what SNA means to a receiver"
        # Every 4-bit enum has room for SNA and gets it.
        if s.choices and s.length == 4:
            assert "SNA" in [str(v) for v in s.choices.values()], f"{s.name}: 4-bit enum without SNA"


def test_gear_tables_name_the_gears_alike(db):
    gear_tables = {s.name: s.choices for _, s in all_signals(db)
                   if s.choices and any(re.fullmatch(r"Gear\d", str(v)) for v in s.choices.values())}
    assert sorted(gear_tables) == sorted(["TCU_OddGearTarget", "TCU_EvenGearTarget", "TCU_GearActual",
                                          "TCU_GearTarget", "DCT_OddGearEngaged", "DCT_EvenGearEngaged"])
    for name, choices in gear_tables.items():
        assert {k: str(v) for k, v in choices.items()} == {k: GEAR_NAMES[k] for k in choices}, name


def test_value_tables_in_message_order():
    """VAL_ lines by ascending message ID, and within a message in signal order."""
    text = dbc_path().read_text()
    order: dict[tuple[int, str], int] = {}
    msg_id = -1
    for line in text.splitlines():
        if (bo := re.match(r"BO_ (\d+) ", line)):
            msg_id = int(bo.group(1))
        elif (sg := re.match(r"\s+SG_ (\w+) ", line)):
            order[(msg_id, sg.group(1))] = len(order)
    keys = [(int(i), name) for i, name in re.findall(r"^VAL_ (\d+) (\w+) ", text, re.M)]
    assert keys, "no VAL_ lines"
    assert all(k in order for k in keys), [k for k in keys if k not in order]
    assert keys == sorted(keys, key=lambda k: (k[0], order[k]))


def _kind(sig) -> str | None:
    if sig.choices:
        return "choice"
    if sig.name.endswith("_AliveCounter"):
        return "counter"
    if sig.name.endswith("_Checksum"):
        return "checksum"
    if sig.length == 1:
        return "flag"
    return None


def test_units_and_ranges(db):
    bad = []
    for m, s in all_signals(db):
        if not s.unit and _kind(s) is None and s.name not in UNITLESS_OK:
            bad.append(f"{s.name}: no unit and not a choice/counter/checksum/flag")
        if s.minimum is None or s.maximum is None or s.minimum > s.maximum:
            bad.append(f"{s.name}: no valid [min|max] range")
            continue
        # The range must be representable in the signal's bits.
        lo_bits = -(1 << (s.length - 1)) if s.is_signed else 0
        hi_bits = (1 << (s.length - 1)) - 1 if s.is_signed else (1 << s.length) - 1
        for v in (s.minimum, s.maximum):
            raw = (v - s.offset) / s.scale
            if not lo_bits - 1e-6 <= raw <= hi_bits + 1e-6:
                bad.append(f"{s.name}: {v} is raw {raw:g}, outside {lo_bits}..{hi_bits} for {s.length} bits")
    assert bad == []


def test_unitless_allowlist_is_current(db):
    names = {s.name: s for _, s in all_signals(db)}
    for name in UNITLESS_OK:
        assert name in names and not names[name].unit and _kind(names[name]) is None, f"{name}: drop it from UNITLESS_OK"


def test_choice_signals_have_value_tables(db):
    sigs = {s.name: s for _, s in all_signals(db)}
    for name in CHOICE_SIGNALS:
        assert sigs[name].choices, f"{name}: no VAL_ table"
    for s in sigs.values():
        if s.choices:
            for value, label in s.choices.items():
                # SNA lies outside [min|max] on purpose: the range covers the real values.
                if label == "SNA":
                    continue
                assert s.minimum <= value <= s.maximum, f"{s.name}: choice {value} outside [{s.minimum}|{s.maximum}]"


def test_comments(db):
    missing = [m.name for m in db.messages if not m.comment]
    missing += [s.name for _, s in all_signals(db) if not s.comment]
    assert missing == []


def test_binding_names_exist(db):
    names = {m.name for m in db.messages}
    assert [n for n in BINDING_MESSAGES if n not in names] == []
    sigs = {s.name for _, s in all_signals(db)}
    assert [n for n in BINDING_SIGNALS if n not in sigs] == []


def test_e2e_layout(db):
    protected = e2e.protected_messages(db)
    assert protected, "no E2E-protected message"
    for m in protected:
        crc = m.get_signal_by_name(f"{m.name}_Checksum")
        ctr = m.get_signal_by_name(f"{m.name}_AliveCounter")
        assert (crc.start, crc.length, crc.byte_order) == (0, 8, "little_endian"), f"{m.name}: checksum not byte 0"
        assert ctr.length == 4 and ctr.maximum == e2e.COUNTER_MAX, f"{m.name}: counter not 4 bits 0..14"
        assert 0 < e2e.data_id(m) <= 0xFFFF


def test_frame_ids_unique_and_standard(db):
    ids = [m.frame_id for m in db.messages]
    assert len(ids) == len(set(ids))
    assert all(not m.is_extended_frame and m.frame_id <= 0x7FF for m in db.messages)


def test_cantools_dump_is_clean():
    proc = subprocess.run([sys.executable, "-m", "cantools", "dump", str(dbc_path())],
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert "DRV_Inputs" in proc.stdout
