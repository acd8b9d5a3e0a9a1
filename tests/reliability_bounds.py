"""The bounds the fault campaign (tests/test_faults_vcan.py) asserts on every run, in one place:
the campaign fails a run whose figure is outside its bound, renders each row's bounds into the
README's reliability table, and tests/test_reliability_readme.py checks that the README's table
states the same bounds. The measured figures are one run's, on a VM (noisy); the bounds are what
is tested. All in ms, after the event each figure names.
"""
from __future__ import annotations

import markdown_tables

# (section, figure) -> (lowest, highest, why); None: no bound on that side.
BOUNDS: dict[tuple[str, str], tuple[float | None, float | None, str]] = {
    ("plant_kill", "safe_ms"): (None, 30.0, "three 10 ms cycles"),
    ("plant_kill", "fault_ms"): (None, 40.0, "the 25 ms timeout, one TCU_Status cycle and 5 ms"),
    ("plant_kill", "heal_ms"): (19.0, 45.0, "not before the 3rd valid frame of each (RECOVERY_FRAMES, 10 ms apart), "
                                            "then one TCU_Status cycle and 15 ms"),
    ("plant_kill", "force_again_ms"): (None, 500.0, "healing, then the re-engagement's fill"),
    ("tcu_kill", "react_ms"): (None, 45.0, "the 25 ms timeout, one 10 ms status cycle and 10 ms"),
    ("tcu_kill", "released_ms"): (None, 225.0, "the 25 ms timeout and 200 ms of travel back from 3000 N"),
    ("tcu_kill", "diag_lost_ms"): (None, 135.0, "the 25 ms timeout, the 100 ms PLANT_Diag cycle and 10 ms"),
    ("tcu_kill", "diag_back_ms"): (None, 135.0, "3 valid frames (20 ms), the 100 ms PLANT_Diag cycle and 15 ms"),
    ("tcu_kill", "follow_ms"): (None, 500.0, "the first Force command over 200 N, then the actuator's travel"),
    ("link", "tcu_resume_ms"): (None, 50.0, "the `ip` command's own run (13 to 25 ms seen), one cycle and 15 ms"),
    ("link", "plant_resume_ms"): (None, 50.0, "as the TCU's"),
    ("link", "heal_after_up_ms"): (None, 100.0, "the first plant frame, 3 valid frames and one TCU_Status cycle, "
                                                "and 35 ms"),
}

# The figures of each row of the table, in the row's order (rows without: the counts are exact).
ROW_FIGURES: dict[str, list[tuple[str, str]]] = {
    "`kill -9` plant (clutch engaged, Force mode)": [("plant_kill", "safe_ms"), ("plant_kill", "fault_ms")],
    "plant restarted 2 s later": [("plant_kill", "heal_ms"), ("plant_kill", "force_again_ms")],
    "`kill -9` TCU": [("tcu_kill", "react_ms"), ("tcu_kill", "released_ms"), ("tcu_kill", "diag_lost_ms")],
    "TCU restarted 2 s later": [("tcu_kill", "diag_back_ms"), ("tcu_kill", "follow_ms")],
    "`ip link set vcan0 down`, 2 s, `up`": [("link", "tcu_resume_ms"), ("link", "plant_resume_ms"),
                                            ("link", "heal_after_up_ms")],
}


def describe(key: tuple[str, str]) -> str:
    lo, hi, why = BOUNDS[key]
    name = key[1].removesuffix("_ms")
    if lo is not None and hi is not None:
        return f"{name} {lo:g}-{hi:g} ms ({why})"
    return f"{name} <= {hi:g} ms ({why})" if hi is not None else f"{name} >= {lo:g} ms ({why})"


# The rows whose checks are counts and rules rather than times.
ROW_RULES: dict[str, str] = {
    "`cangen vcan0 -g 0 -i` flood": "each median within 5 % of its cycle, each gap <= 3 cycles (a gap only with a "
                                    "stall the probe saw is run again); Unknown, Malformed, E2eDropped grow, Unknown and "
                                    "Malformed no more than the log carried; each loss after 25 ms without an E2E-valid "
                                    "frame (less 6 ms), each TCU_FaultActive within 0.5 s after one, or with "
                                    "GearImplausible after a forged frame E2E let through; each lever position E2E let "
                                    "through in one frame answered by LeverUnconfirmed within 50 ms, none without one, "
                                    "and no LeverUnconfirmed or ShiftRequestUnconfirmed outside the flood; "
                                    "each SpeedImplausible or TorqueImplausible after a frame off its neighbours' "
                                    "values, each ForceImplausible after a frame clamping short of any kiss point and "
                                    "one after each such frame, each ClampUnconfirmed after a frame of its force, none "
                                    "outside the flood; no gear change but the TCU's "
                                    "own shifts",
    "DRV_Inputs with a": "E2eDropped + exactly the frames injected (within the log replay's resyncs)",
    "all injected frames": "the total within the log replay's resyncs; TCU_FaultActive only after a monitored "
                           "message had no valid frame for 25 ms (less 6 ms); gears only by the schedule",
    "DCT_Status with": "E2eDropped + exactly the frames injected (within the log replay's resyncs)",
    "all forged DCT_Status": "TCU_FaultActive only after a plant-status loss; no both-Open command; no gear change "
                             "but the TCU's own",
}


def row_bounds(label: str) -> str:
    """The bound column of the row whose fault column is ``label``."""
    key = row_key(label)
    if key in ROW_FIGURES:
        return "; ".join(describe(f) for f in ROW_FIGURES[key])
    return ROW_RULES[key]


# How the campaign's failure messages name each section: its tests select their failures by
# these prefixes (test_faults_vcan.py), so a bound's failure must carry its section's.
SECTION_LABEL = {"plant_kill": "plant kill", "tcu_kill": "TCU kill", "link": "link down/up"}


def violations(result: dict) -> list[str]:
    """Each figure outside its bound or missing, as a failure message."""
    out = []
    for (section, name), (lo, hi, why) in BOUNDS.items():
        v = result.get(section, {}).get(name)
        label = SECTION_LABEL[section]
        if v is None:
            out.append(f"{label}: {name} not measured")
        elif (lo is not None and v < lo) or (hi is not None and v > hi):
            out.append(f"{label}: {name} {v:.1f} ms outside its bound: {describe((section, name))}")
    return out


def row_key(label: str) -> str:
    """The key of ROW_FIGURES or ROW_RULES that names the row ``label``."""
    for key in [*ROW_FIGURES, *ROW_RULES]:
        if label.startswith(key):
            return key
    raise KeyError(f"no bound for the reliability row {label!r}")


def parse_table(text: str) -> list[list[str]]:
    """The rows of the first table in ``text`` whose header starts with "| fault |"."""
    return markdown_tables.parse_table(text, "| fault |")


def readme_table(readme: str) -> str:
    """The README's reliability table: between its generated-table markers."""
    begin, end = "<!-- reliability table:", "<!-- end of reliability table -->"
    a = readme.index(begin)
    return readme[readme.index("\n", a) + 1:readme.index(end)]
