"""AUTOSAR E2E profile 1 (DataIDMode BOTH), parameterised entirely by the DBC.

Why this exists: the TCU rejects frames whose checksum or alive counter is
wrong, so every Python sender (the driver node, test generators) must protect
its frames exactly like the Rust side (``dct_dbc::e2e``) and any profile-1 tool.
The reference is the third-party ``autosar-e2e`` package: the shared vectors in
``dbc/e2e-vectors.json`` come from it and tools/tests/test_e2e.py checks this
module against them.

Layout (see the DBC comments): a message is protected when it carries the
``E2E_DataID`` attribute.  Byte 0 is ``<Msg>_Checksum`` = CRC-8/GSM-A over
``[data_id & 0xFF, data_id >> 8] + payload[1:DLC]``; ``<Msg>_AliveCounter``
(where the DBC puts it: the low nibble of byte 1 today) counts 0..14 and wraps 14 -> 0.
``Receiver`` is the receiving side, the same rules as the Rust ``dct_dbc::e2e::Receiver``.
"""

from __future__ import annotations

from typing import Any, Mapping

__all__ = [
    "COUNTER_MAX",
    "crc8_gsm_a",
    "data_id",
    "is_protected",
    "protected_messages",
    "next_counter",
    "encode_protected",
    "compute_checksum",
    "check",
    "alive_counter",
    "with_counter",
    "DEFAULT_MAX_DELTA",
    "Receiver",
]

#: Highest alive counter value; profile 1 reserves 15, so the counter wraps 14 -> 0.
COUNTER_MAX = 14

_POLY = 0x1D


def _make_table() -> list[int]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ _POLY) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return table


_TABLE = _make_table()


def crc8_gsm_a(data: bytes | bytearray | list[int]) -> int:
    """CRC-8/GSM-A: poly 0x1D, init 0x00, no xor-out, not reflected (check 0x37).

    Why this one: the E2E library chains ``Crc_CalculateCRC8`` (SAE J1850, init and
    xor-out 0xFF) with IsFirstCall = FALSE and XORs the start value and the result
    with 0xFF, which cancels both."""
    crc = 0x00
    for byte in data:
        crc = _TABLE[crc ^ byte]
    return crc


def _message(db: Any, msg_name: str) -> Any:
    return db.get_message_by_name(msg_name)


def data_id(msg: Any) -> int | None:
    """The message's ``E2E_DataID`` from the DBC, or None when it is not protected."""
    attrs = msg.dbc.attributes if msg.dbc is not None else {}
    attr = attrs.get("E2E_DataID")
    return None if attr is None else int(attr.value)


def is_protected(msg: Any) -> bool:
    """True when the DBC sets ``E2E_DataID`` explicitly on this message."""
    return data_id(msg) is not None


def protected_messages(db: Any) -> list[Any]:
    """All E2E-protected messages of the database, in DBC order."""
    return [m for m in db.messages if is_protected(m)]


def next_counter(counter: int) -> int:
    """The alive counter after ``counter`` (14 wraps to 0)."""
    return (counter + 1) % (COUNTER_MAX + 1)


def _signal_names(msg: Any) -> tuple[str, str]:
    crc_name = f"{msg.name}_Checksum"
    ctr_name = f"{msg.name}_AliveCounter"
    crc_sig = msg.get_signal_by_name(crc_name)
    # The CRC is computed over bytes 1.., so it must sit alone in byte 0.
    if crc_sig.start != 0 or crc_sig.length != 8 or crc_sig.byte_order != "little_endian":
        raise ValueError(f"{crc_name} must be bits 0..7 (byte 0), got start={crc_sig.start} length={crc_sig.length}")
    msg.get_signal_by_name(ctr_name)  # raises KeyError when missing
    return crc_name, ctr_name


def compute_checksum(msg: Any, data: bytes) -> int:
    """CRC the message's byte 0 should hold for ``data`` (byte 0 itself is ignored)."""
    did = data_id(msg)
    if did is None:
        raise ValueError(f"{msg.name} has no E2E_DataID attribute: it is not E2E protected")
    return crc8_gsm_a(bytes([did & 0xFF, (did >> 8) & 0xFF]) + bytes(data[1 : msg.length]))


def encode_protected(db: Any, msg_name: str, signals: Mapping[str, Any], counter: int) -> bytes:
    """Encode ``signals`` (physical values or choice names) with counter and checksum set.

    ``signals`` need not contain the checksum or counter; any value given for
    them is replaced.  Encoding is strict: out-of-range values raise.
    """
    if not 0 <= counter <= COUNTER_MAX:
        raise ValueError(f"alive counter {counter} outside 0..{COUNTER_MAX}")
    msg = _message(db, msg_name)
    crc_name, ctr_name = _signal_names(msg)
    values = dict(signals)
    values[crc_name] = 0
    values[ctr_name] = counter
    data = bytearray(msg.encode(values, scaling=True, strict=True))
    data[0] = compute_checksum(msg, bytes(data))
    return bytes(data)


def check(db: Any, msg_name: str, data: bytes) -> bool:
    """True when ``data`` has the DBC length, a valid alive counter and a correct checksum."""
    msg = _message(db, msg_name)
    if len(data) != msg.length:
        return False
    _, ctr_name = _signal_names(msg)
    raw = msg.decode(bytes(data), decode_choices=False, scaling=False)
    if not 0 <= int(raw[ctr_name]) <= COUNTER_MAX:
        return False
    return data[0] == compute_checksum(msg, bytes(data))


def _counter_field(msg: Any) -> tuple[int, int]:
    """(start bit, mask) of the message's alive counter, from the DBC (little-endian signals only)."""
    _, ctr_name = _signal_names(msg)
    sig = msg.get_signal_by_name(ctr_name)
    if sig.byte_order != "little_endian" or sig.is_signed:
        raise ValueError(f"{ctr_name} must be an unsigned little-endian signal")
    return sig.start, (1 << sig.length) - 1


def alive_counter(db: Any, msg_name: str, data: bytes) -> int:
    """The raw ``<Msg>_AliveCounter`` of a frame, read where the DBC puts it.

    Plain bit arithmetic on the DBC's start bit and length, not a cantools decode
    of the whole frame: dct-inject runs it on every frame in a slow VM."""
    start, mask = _counter_field(_message(db, msg_name))
    return (int.from_bytes(bytes(data), "little") >> start) & mask


def with_counter(db: Any, msg_name: str, data: bytes, counter: int) -> bytearray:
    """``data`` with the alive counter set to ``counter`` (0..15, where the DBC puts it) and the checksum redone."""
    msg = _message(db, msg_name)
    start, mask = _counter_field(msg)
    if not 0 <= counter <= mask:
        raise ValueError(f"alive counter {counter} does not fit {mask.bit_length()} bits")
    n = len(data)
    v = (int.from_bytes(bytes(data), "little") & ~(mask << start)) | (counter << start)
    d = bytearray(v.to_bytes(n, "little"))
    d[0] = compute_checksum(msg, bytes(d))
    return d


#: Gap allowed between two accepted counters (one lost frame in between), profile 1's MaxDeltaCounter.
DEFAULT_MAX_DELTA = 2


class Receiver:
    """Profile 1 receiver for one message, as ``dct_dbc::e2e::Receiver`` in Rust.

    ``check(data)`` returns the verdict: "ok" (checksum right, counter advanced by
    1..max_delta, or the first frame after a resync), "wrong_crc" (also a length
    other than the DBC's), "invalid_counter" (15), "repeated" (same counter as the
    last frame) or "jump" (more than max_delta).  The counter of a repeated or
    jumped frame becomes the last one (so the frame after a jump is checked against
    it); a wrong checksum or counter 15 leaves the sequence alone.  ``resync()``
    forgets the sequence (after a timeout).  ``counts`` counts each verdict.
    """

    VERDICTS = ("ok", "wrong_crc", "invalid_counter", "repeated", "jump")

    def __init__(self, db: Any, msg_name: str, max_delta: int = DEFAULT_MAX_DELTA) -> None:
        self.db, self.msg_name = db, msg_name
        self.msg = _message(db, msg_name)
        if data_id(self.msg) is None:
            raise ValueError(f"{msg_name} has no E2E_DataID attribute: it is not E2E protected")
        _signal_names(self.msg)  # both E2E signals where the CRC must be, or raise
        self.max_delta = min(max(max_delta, 1), COUNTER_MAX)
        self.last: int | None = None
        self.counts = dict.fromkeys(self.VERDICTS, 0)

    def resync(self) -> None:
        self.last = None

    def _judge(self, data: bytes) -> str:
        if len(data) != self.msg.length or data[0] != compute_checksum(self.msg, bytes(data)):
            return "wrong_crc"
        c = alive_counter(self.db, self.msg_name, data)
        if c > COUNTER_MAX:
            return "invalid_counter"
        last, self.last = self.last, c
        if last is None:
            return "ok"
        delta = (c - last) % (COUNTER_MAX + 1)
        return "repeated" if delta == 0 else ("ok" if delta <= self.max_delta else "jump")

    def check(self, data: bytes) -> str:
        v = self._judge(data)
        self.counts[v] += 1
        return v

    @property
    def dropped(self) -> int:
        return sum(n for k, n in self.counts.items() if k != "ok")
