"""candump log parsing: round trip, skipped frame kinds, and bad lines that never crash.

The IDs here are deliberately none of the DBC's: the parser knows no CAN matrix.
"""

from __future__ import annotations

import io

import pytest

from dct_tools import candump
from dct_tools.candump import Frame


def test_round_trip(tmp_path):
    frames = [
        Frame(1699999999.123456, "vcan0", 0x123, False, bytes.fromhex("0011223344556677")),
        Frame(1699999999.133457, "vcan0", 0x3A5, False, b""),
        Frame(1699999999.200001, "can1", 0x12345678, True, b"\x01\x02"),
        Frame(0.5, "vcan0", 0x7FF, False, b"\xff"),
    ]
    path = tmp_path / "x.log"
    assert candump.write_log(path, frames) == 4
    text = path.read_text()
    assert text.splitlines()[0] == "(1699999999.123456) vcan0 123#0011223344556677"
    assert "(0000000000.500000) vcan0 7FF#FF" in text
    back, stats = candump.read_log(path)
    assert back == frames
    assert stats.frames == 4 and not stats.bad


def test_extended_and_fd():
    f = candump.parse_line("(1.000000) vcan0 00000123#AA")
    assert f.is_extended and f.arbitration_id == 0x123
    fd = candump.parse_line("(1.000000) vcan0 123##1" + "00" * 12)
    assert fd.is_fd and len(fd.data) == 12


def test_remote_error_blank_and_bad_lines_are_counted(tmp_path):
    lines = [
        "(1.000000) vcan0 123#0011",
        "(1.010000) vcan0 123#R",
        "(1.020000) vcan0 123#R4",
        "(1.030000) vcan0 20000080#0000000000000000",
        "",
        "garbage",
        "(1.040000) vcan0 123#00112",  # odd hex digits
        "(nan) vcan0 123#00",
        "(1.050000 vcan0 123#00",
        "(1.060000) vcan0 1230#00",  # 4-digit id
        "(1.070000) vcan0 800#00",  # over 11 bits: not a standard frame
        "(1.080000) vcan0 123#001122334455667788",  # 9 bytes
        "(1.090000) vcan0 123#ZZ",
        "(1.100000) vcan0 124#01",
    ]
    path = tmp_path / "mixed.log"
    path.write_text("\n".join(lines) + "\n")
    warn = io.StringIO()
    stats = candump.ParseStats()
    frames = list(candump.iter_log(path, stats, warn=warn))
    assert [f.arbitration_id for f in frames] == [0x123, 0x124]
    assert (stats.frames, stats.remote, stats.error, stats.blank) == (2, 2, 1, 1)
    assert len(stats.bad) == 8
    assert stats.bad[0].startswith(f"{path}:6: ")
    assert f"{path}:7:" in stats.bad[1] and "odd number" in stats.bad[1]
    assert warn.getvalue().count("warning:") == 8


def test_truncated_last_line_and_binary_junk(tmp_path):
    path = tmp_path / "cut.log"
    path.write_bytes(b"(1.000000) vcan0 123#00\n(1.010000) vcan0 11\xff\xfe")
    frames, stats = candump.read_log(path, warn=None)
    assert len(frames) == 1 and len(stats.bad) == 1 and ":2:" in stats.bad[0]


def test_direction_suffix_accepted():
    f = candump.parse_line("(1.000000) vcan0 123#0011 R")
    assert isinstance(f, Frame) and f.data == b"\x00\x11"


@pytest.mark.parametrize("line", ["(1.0) vcan0", "(1.0) vcan0 123", "(x) vcan0 123#00"])
def test_parse_line_raises_candump_error(line):
    with pytest.raises(candump.CandumpError):
        candump.parse_line(line)
