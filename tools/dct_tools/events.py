"""Events of the node binaries (``tcu``/``plant --events FILE``): one JSON object a line.

The cores report what they detect (a lost or healed message, a DTC raised or healed,
a shift phase change, a refused request, an E2E drop) as typed events; the binaries
write them with ``node``, ``t`` (node time, s), ``wall`` (Unix time, s: the axis of
candump's kernel timestamps) and ``event`` (the kind), plus the kind's fields (see
``dct_io::shell::event_json``). Tests read these instead of log text.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any


class EventsError(ValueError):
    """A line of an events file that is not an event; the message names file and line."""


def read(path: Path | str) -> list[dict[str, Any]]:
    """Every event in ``path``, in file order. A missing file is an error; a last line
    cut short by a killed node is skipped (the node was killed mid-write)."""
    p = Path(path)
    text = p.read_text(errors="replace")
    lines = text.split("\n")
    # Every event ends with a newline; text after the last one is a write cut short.
    unfinished = len(lines) if not text.endswith("\n") else 0
    out: list[dict[str, Any]] = []
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            e = json.loads(line)
        except json.JSONDecodeError as exc:
            if n == unfinished:
                continue
            raise EventsError(f"{p}:{n}: not a JSON object: {exc}") from None
        if not isinstance(e, dict) or "event" not in e or "wall" not in e:
            raise EventsError(f"{p}:{n}: not an event (needs 'event' and 'wall')")
        out.append(e)
    return out


def select(events: list[dict[str, Any]], kind: str, **fields: Any) -> list[dict[str, Any]]:
    """The events of ``kind`` whose fields equal ``fields``."""
    return [e for e in events if e.get("event") == kind and all(e.get(k) == v for k, v in fields.items())]
