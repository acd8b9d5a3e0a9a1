"""E2E protection: the CRC must match AUTOSAR's CRC-8 SAE J1850 and the Rust `crc` crate."""

from __future__ import annotations

import re

import pytest

from dct_tools import dbc_path, e2e, load_db

# AUTOSAR "Specification of CRC Routines", CRC8 (SAE J1850) example table.
AUTOSAR_VECTORS = [
    (bytes([0x00, 0x00, 0x00, 0x00]), 0x59),
    (bytes([0xF2, 0x01, 0x83]), 0x37),
    (bytes([0x0F, 0xAA, 0x00, 0x55]), 0x79),
    (bytes([0x00, 0xFF, 0x55, 0x11]), 0xB8),
    (bytes([0x33, 0x22, 0x55, 0xAA, 0xBB, 0xCC, 0xDD, 0xEE, 0xFF]), 0xCB),
    (bytes([0x92, 0x6B, 0x55]), 0x8C),
    (bytes([0xFF, 0xFF, 0xFF, 0xFF]), 0x74),
]


@pytest.fixture(scope="module")
def db():
    return load_db()


def test_check_value():
    assert e2e.crc8_sae_j1850(b"123456789") == 0x4B


@pytest.mark.parametrize("data,crc", AUTOSAR_VECTORS, ids=[d.hex() for d, _ in AUTOSAR_VECTORS])
def test_autosar_vectors(data, crc):
    assert e2e.crc8_sae_j1850(data) == crc


def test_bitwise_reference_agrees_with_table():
    """A straight bit-by-bit implementation of the definition, to guard the table."""

    def slow(data: bytes) -> int:
        crc = 0xFF
        for b in data:
            crc ^= b
            for _ in range(8):
                crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        return crc ^ 0xFF

    for n in range(256):
        data = bytes([n, (n * 7) & 0xFF, 0xA5])
        assert e2e.crc8_sae_j1850(data) == slow(data)


def test_counter_wraps_14_to_0():
    seq = [0]
    for _ in range(30):
        seq.append(e2e.next_counter(seq[-1]))
    assert seq[:16] == list(range(15)) + [0]
    assert max(seq) == 14


def test_protected_messages_come_from_dbc(db):
    # Read the DBC's BA_ "E2E_DataID" lines independently of cantools' attribute parsing.
    text = dbc_path().read_text()
    by_id = {int(i): int(v) for i, v in re.findall(r'^BA_ "E2E_DataID" BO_ (\d+) (\d+);', text, re.M)}
    assert len(by_id) == 3
    want = {db.get_message_by_frame_id(i).name: v for i, v in by_id.items()}
    assert {m.name: e2e.data_id(m) for m in e2e.protected_messages(db)} == want
    assert set(want) == {"DRV_Inputs", "TCU_ClutchCmd", "TCU_GearCmd"}
    assert e2e.data_id(db.get_message_by_name("TCU_Status")) is None


def test_encode_and_check(db):
    sig = {"DRV_Selector": "D", "DRV_ThrottlePedal": 25.0, "DRV_BrakePedal": 0.0, "DRV_ShiftRequest": "None",
           "DRV_RoadGrade": 0.0}
    data = e2e.encode_protected(db, "DRV_Inputs", sig, 3)
    raw = db.decode_message("DRV_Inputs", data, decode_choices=False, scaling=False)
    assert raw["DRV_Inputs_AliveCounter"] == 3
    d = db.get_message_by_name("DRV_Inputs").get_signal_by_name("DRV_Selector").choice_to_number("D")
    assert raw["DRV_Selector"] == d and raw["DRV_ThrottlePedal"] == 250  # 25 % at 0.1 %/bit
    # Checksum over the data ID, low byte first, then bytes 1..7.
    did = e2e.data_id(db.get_message_by_name("DRV_Inputs"))
    assert data[0] == e2e.crc8_sae_j1850(bytes([did & 0xFF, did >> 8]) + data[1:])
    assert e2e.check(db, "DRV_Inputs", data)


def test_check_rejects_corruption(db):
    sig = {"TCU_OddGearTarget": "Gear1", "TCU_EvenGearTarget": "Gear2"}
    data = bytearray(e2e.encode_protected(db, "TCU_GearCmd", sig, 14))
    assert e2e.check(db, "TCU_GearCmd", bytes(data))
    for i in range(8):
        bad = bytearray(data)
        bad[i] ^= 0x10
        assert not e2e.check(db, "TCU_GearCmd", bytes(bad)), f"flip in byte {i} undetected"
    assert not e2e.check(db, "TCU_GearCmd", bytes(data[:7])), "short frame accepted"
    # Counter 15 is invalid even with a matching CRC.
    assert not e2e.check(db, "TCU_GearCmd", _with_counter_15(db, "TCU_GearCmd", bytes(data)))


def test_data_id_is_part_of_crc(db):
    """Same payload under two data IDs must give different checksums (masquerade protection)."""
    a = db.get_message_by_name("TCU_ClutchCmd")
    b = db.get_message_by_name("TCU_GearCmd")
    payload = bytes(8)
    assert e2e.compute_checksum(a, payload) != e2e.compute_checksum(b, payload)


def test_counter_out_of_range_rejected(db):
    with pytest.raises(ValueError):
        e2e.encode_protected(db, "TCU_GearCmd", {"TCU_OddGearTarget": "None", "TCU_EvenGearTarget": "None"}, 15)


def _drv(db, counter, **changes):
    sig = {"DRV_Selector": "D", "DRV_ThrottlePedal": 10.0, "DRV_BrakePedal": 0.0, "DRV_ShiftRequest": "None",
           "DRV_RoadGrade": 0.0, **changes}
    return e2e.encode_protected(db, "DRV_Inputs", sig, counter)


def test_alive_counter_is_decoded_from_the_dbc(db):
    for c in (0, 7, 14):
        assert e2e.alive_counter(db, "DRV_Inputs", _drv(db, c)) == c


def test_receiver_accepts_a_sequence_with_one_lost_frame_and_wraps(db):
    r = e2e.Receiver(db, "DRV_Inputs")
    assert [r.check(_drv(db, c)) for c in (13, 14, 0, 2, 3)] == ["ok"] * 5
    assert r.counts["ok"] == 5 and r.dropped == 0


def test_receiver_drops_repeats_jumps_and_bad_crcs_then_resumes(db):
    """The same sequence as dct_dbc's receiver_tests (Rust)."""
    r = e2e.Receiver(db, "DRV_Inputs")
    bad = bytearray(_drv(db, 10))
    bad[0] ^= 0xFF
    got = [r.check(_drv(db, 5)), r.check(_drv(db, 5)), r.check(_drv(db, 9)), r.check(bytes(bad)), r.check(_drv(db, 10))]
    assert got == ["ok", "repeated", "jump", "wrong_crc", "ok"]  # 10 follows the jumped 9
    assert r.dropped == 3 and r.counts["jump"] == 1
    r.resync()
    assert r.check(_drv(db, 3)) == "ok"  # any counter after a resync
    assert r.check(_drv(db, 3)[:7]) == "wrong_crc"  # short frame


def _with_counter_15(db, name, data):
    """``data`` with the alive counter (where the DBC puts it) set to 15 and a matching CRC."""
    msg = db.get_message_by_name(name)
    raw = msg.decode(data, decode_choices=False, scaling=False)
    raw[f"{name}_AliveCounter"] = 15
    out = bytearray(msg.encode(raw, scaling=False, strict=False))
    out[0] = e2e.compute_checksum(msg, bytes(out))
    return bytes(out)


def test_receiver_rejects_counter_15_without_moving_the_sequence(db):
    r = e2e.Receiver(db, "DRV_Inputs")
    assert r.check(_drv(db, 4)) == "ok"
    assert r.check(_with_counter_15(db, "DRV_Inputs", _drv(db, 4))) == "invalid_counter"
    assert r.check(_drv(db, 5)) == "ok" and r.counts["invalid_counter"] == 1
    with pytest.raises(ValueError):
        e2e.Receiver(db, "TCU_Status")


def test_with_counter_sets_the_counter_where_the_dbc_puts_it(db):
    data = _drv(db, 3)
    for c in (0, 9, 14):
        d = e2e.with_counter(db, "DRV_Inputs", data, c)
        raw = db.decode_message("DRV_Inputs", bytes(d), decode_choices=False, scaling=False)
        assert raw["DRV_Inputs_AliveCounter"] == c and e2e.check(db, "DRV_Inputs", bytes(d))
        # every other signal unchanged
        before = db.decode_message("DRV_Inputs", data, decode_choices=False, scaling=False)
        assert {k: v for k, v in raw.items() if not k.endswith(("_AliveCounter", "_Checksum"))} == \
            {k: v for k, v in before.items() if not k.endswith(("_AliveCounter", "_Checksum"))}
    assert not e2e.check(db, "DRV_Inputs", bytes(e2e.with_counter(db, "DRV_Inputs", data, 15)))
    with pytest.raises(ValueError):
        e2e.with_counter(db, "DRV_Inputs", data, 16)
