"""Read and write can-utils ``candump -l`` / ``-L`` log files.

Why our own parser: the checks must never crash halfway through a long
recording because of one truncated line (a killed candump leaves one), and
they must say *where* the bad line is.  Remote and error frames carry no
signal data, so they are skipped and counted rather than treated as errors.

Line format (the IDs are examples, none of the DBC's)::

    (1699999999.123456) vcan0 123#0011223344556677      classic data frame
    (1699999999.123456) vcan0 12345678#00               extended id (8 hex digits)
    (1699999999.123456) vcan0 123#R   /  123#R8         remote frame (skipped)
    (1699999999.123456) vcan0 20000080#0000000000000000 error frame (skipped)
    (1699999999.123456) vcan0 123##1001122              CAN FD (flags nibble, then data)

Why not python-can's ``can.CanutilsLogReader`` (python-can 4.6.1, checked
2026-12-15): it raises ValueError at the first malformed line and ends the
iteration there, without a line number ("not enough values to unpack" for a
truncated ``(1.01) vcan0 11``), so one cut-off last line loses the whole read;
it silently accepts an odd number of data digits (``123#00112`` becomes
``00 11 02``) and IDs of any length (``1230#`` as an extended 0x1230); it takes
only error frames with CAN_ERR_BUSERROR set for error frames (``20000004#...``
becomes a data frame with ID 4); and it rejects ``_DLC`` suffixes.  Those are the
cases this parser exists for (tools/tests/test_candump.py), so it stays; frames
are handed on as our ``Frame`` tuples rather than ``can.Message``.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Iterable, Iterator, NamedTuple

__all__ = ["Frame", "ParseStats", "CandumpError", "parse_line", "iter_log", "read_log", "format_line", "write_log"]

CAN_EFF_FLAG = 0x80000000
CAN_RTR_FLAG = 0x40000000
CAN_ERR_FLAG = 0x20000000
CAN_EFF_MASK = 0x1FFFFFFF
CAN_SFF_MASK = 0x7FF


class Frame(NamedTuple):
    """One data frame of a log; ``timestamp`` in seconds as candump wrote it."""

    timestamp: float
    channel: str
    arbitration_id: int
    is_extended: bool
    data: bytes
    is_fd: bool = False


class CandumpError(ValueError):
    """A line that is not a candump log record."""


class _Skip(NamedTuple):
    kind: str  # "remote" or "error"


@dataclass
class ParseStats:
    """What a read skipped, so callers can report it instead of silently losing data."""

    lines: int = 0
    frames: int = 0
    remote: int = 0
    error: int = 0
    blank: int = 0
    bad: list[str] = field(default_factory=list)  # "file:line: reason"

    def summary(self) -> str:
        return (
            f"{self.frames} data frames, {self.remote} remote and {self.error} error frames skipped, "
            f"{len(self.bad)} bad lines"
        )


def _parse_hex(text: str, what: str) -> int:
    try:
        return int(text, 16)
    except ValueError:
        raise CandumpError(f"bad {what} {text!r}") from None


def _parse_data(text: str) -> bytes:
    if len(text) % 2:
        raise CandumpError(f"odd number of hex digits in data {text!r}")
    try:
        return bytes.fromhex(text)
    except ValueError:
        raise CandumpError(f"bad data {text!r}") from None


def parse_line(line: str) -> Frame | _Skip | None:
    """Parse one line: a Frame, a skip marker for remote/error frames, or None for blank lines.

    Raises CandumpError with a short reason for anything else.
    """
    text = line.strip()
    if not text:
        return None
    parts = text.split()
    # Newer can-utils may append a direction flag (" R"/" T") to each record.
    if len(parts) == 4 and parts[3] in ("R", "T"):
        parts = parts[:3]
    if len(parts) != 3:
        raise CandumpError(f"expected '(timestamp) channel id#data', got {len(parts)} fields")
    stamp, channel, frame = parts
    if not (stamp.startswith("(") and stamp.endswith(")")):
        raise CandumpError(f"timestamp {stamp!r} not in parentheses")
    try:
        timestamp = float(stamp[1:-1])
    except ValueError:
        raise CandumpError(f"bad timestamp {stamp!r}") from None
    if not math.isfinite(timestamp):
        raise CandumpError(f"bad timestamp {stamp!r}")
    if "#" not in frame:
        raise CandumpError(f"no '#' in frame {frame!r}")
    id_text, _, rest = frame.partition("#")
    if len(id_text) not in (3, 8):
        raise CandumpError(f"id {id_text!r} must have 3 (standard) or 8 (extended) hex digits")
    can_id = _parse_hex(id_text, "id")
    is_extended = len(id_text) == 8
    if is_extended and can_id & CAN_ERR_FLAG:
        _parse_data(rest)  # still validate, a garbled error frame is a bad line
        return _Skip("error")
    if is_extended and can_id & ~CAN_EFF_MASK:
        raise CandumpError(f"extended id {id_text!r} over 29 bits")
    if not is_extended and can_id > CAN_SFF_MASK:
        raise CandumpError(f"standard id {id_text!r} over 11 bits")
    is_fd = False
    if rest.startswith("#"):  # CAN FD: '##' + one flags nibble + data
        if len(rest) < 2:
            raise CandumpError("CAN FD frame without flags nibble")
        _parse_hex(rest[1], "FD flags")
        rest = rest[2:]
        is_fd = True
    elif rest[:1] in ("R", "r"):
        dlc = rest[1:]
        if dlc and not (len(dlc) == 1 and dlc in "012345678"):
            raise CandumpError(f"bad remote frame DLC {dlc!r}")
        return _Skip("remote")
    # Some can-utils versions write '_' + DLC code for classic frames with len 8 and DLC 9..15.
    rest = rest.split("_", 1)[0]
    data = _parse_data(rest)
    if len(data) > (64 if is_fd else 8):
        raise CandumpError(f"{len(data)} data bytes is too many")
    return Frame(timestamp, channel, can_id, is_extended, data, is_fd)


def iter_log(
    source: str | Path | Iterable[str],
    stats: ParseStats | None = None,
    name: str | None = None,
    warn: IO[str] | None = None,
) -> Iterator[Frame]:
    """Yield the data frames of a log, skipping (and counting) everything else.

    ``source`` is a path or any iterable of lines.  Bad lines are recorded in
    ``stats.bad`` as ``file:line: reason`` and, when ``warn`` is a stream,
    printed there; iteration always goes on.
    """
    stats = stats if stats is not None else ParseStats()
    if isinstance(source, (str, Path)):
        label = name or str(source)
        with open(source, encoding="utf-8", errors="replace") as fh:
            yield from _iter_lines(fh, stats, label, warn)
    else:
        yield from _iter_lines(source, stats, name or "<lines>", warn)


def _iter_lines(lines: Iterable[str], stats: ParseStats, label: str, warn: IO[str] | None) -> Iterator[Frame]:
    for lineno, line in enumerate(lines, start=1):
        stats.lines += 1
        try:
            rec = parse_line(line)
        except CandumpError as exc:
            msg = f"{label}:{lineno}: {exc}"
            stats.bad.append(msg)
            if warn is not None:
                print(f"warning: {msg}", file=warn)
            continue
        if rec is None:
            stats.blank += 1
        elif isinstance(rec, _Skip):
            if rec.kind == "remote":
                stats.remote += 1
            else:
                stats.error += 1
        else:
            stats.frames += 1
            yield rec


def read_log(source: str | Path | Iterable[str], warn: IO[str] | None = sys.stderr) -> tuple[list[Frame], ParseStats]:
    """Read a whole log into memory: (frames, stats)."""
    stats = ParseStats()
    frames = list(iter_log(source, stats, warn=warn))
    return frames, stats


def format_line(frame: Frame) -> str:
    """One candump ``-l`` record (no newline), the inverse of parse_line for data frames."""
    stamp = f"{frame.timestamp:017.6f}"
    can_id = f"{frame.arbitration_id:08X}" if frame.is_extended else f"{frame.arbitration_id:03X}"
    sep = "##0" if frame.is_fd else "#"
    return f"({stamp}) {frame.channel} {can_id}{sep}{bytes(frame.data).hex().upper()}"


def write_log(target: str | Path | IO[str], frames: Iterable[Frame]) -> int:
    """Write frames as a candump log; returns the number of lines written."""
    if isinstance(target, (str, Path)):
        with open(target, "w", encoding="utf-8") as fh:
            return write_log(fh, frames)
    count = 0
    for frame in frames:
        target.write(format_line(frame) + "\n")
        count += 1
    return count
