"""Comparisons of lockstep logs, shared by the lockstep tests over vcan0
(test_scenarios_vcan.py) and over udp_multicast (test_lockstep_udp.py).

A lockstep log has virtual timestamps, so two runs of one scenario must give the same
bytes, and the in-process dct-sim log of it must hold the same frames but for the
lockstep protocol's SIM_* frames (dct-sim's in-process bus does not carry them).  The
channel field is left out of that comparison: the candump log names the bus it was
recorded on (vcan0, or the udp_multicast group), dct-sim's names vcan0.
"""

from __future__ import annotations

from dct_tools import load_db


def first_difference(a: bytes, b: bytes) -> str:
    la, lb = a.decode().splitlines(), b.decode().splitlines()
    i = next((i for i, (x, y) in enumerate(zip(la, lb)) if x != y), min(len(la), len(lb)))
    return (f"from line {i + 1}: {la[i] if i < len(la) else '(end)'} vs {lb[i] if i < len(lb) else '(end)'} "
            f"({len(la)} and {len(lb)} lines)")


def _sim_ids() -> set[str]:
    return {f"{m.frame_id:08X}" if m.is_extended_frame else f"{m.frame_id:03X}"
            for m in load_db().messages if m.name.startswith("SIM_")}


def frames_without_sim(text: str) -> list[str]:
    """A candump log's lines as 'TIMESTAMP FRAME' (no channel), the SIM_* frames left out."""
    ids = _sim_ids()
    out = []
    for line in text.splitlines():
        parts = line.split(" ")
        if len(parts) == 3 and parts[2].split("#")[0] not in ids:
            out.append(f"{parts[0]} {parts[2]}")
    return out


def sim_difference(lockstep_log: str, sim_log: str) -> tuple[str | None, int]:
    """(None, frames) when the lockstep log without its SIM_* frames is the dct-sim log frame
    for frame; else (where they first differ, frames)."""
    a, b = frames_without_sim(lockstep_log), frames_without_sim(sim_log)
    if a == b:
        return None, len(a)
    i = next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), min(len(a), len(b)))
    return (f"from frame {i + 1}: {a[i] if i < len(a) else '(end)'} vs {b[i] if i < len(b) else '(end)'} "
            f"({len(a)} and {len(b)} frames)"), len(a)
