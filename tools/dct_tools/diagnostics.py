"""The TCU's diagnostic description (``uds/diagnostics.toml``) for the Python side.

The Rust UDS server embeds the same file; the README's diagnostics tables are
generated here from it (``readme_tables``) and ``tests/test_uds_readme.py`` fails
when the README and the file disagree. The third-party test client
(``tests/uds_udp_probe.py``) reads the file with tomllib on its own and does not
use this module.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

DESCRIPTION = Path(__file__).resolve().parents[2] / "uds" / "diagnostics.toml"


def load(path: Path = DESCRIPTION) -> dict[str, Any]:
    return tomllib.loads(path.read_text())


def _sessions(names: list[str]) -> str:
    return ", ".join(names)


def readme_tables(desc: dict[str, Any]) -> str:
    """Markdown: the services, the DIDs, the routines and the DTCs of the description."""
    out = ["| SID | service | sessions |", "|---|---|---|"]
    for s in desc["service"]:
        out.append(f"| `{s['id']:02X}` | {s['name']} | {_sessions(s['sessions'])} |")
    out += ["", "| DID | name | bytes | encoding | unit | read in |", "|---|---|---|---|---|---|"]
    for d in desc["did"]:
        if d["kind"] == "ascii":
            enc = "ASCII"
        else:
            enc = f"{'signed' if d['kind'] == 'sint' else 'unsigned'} x {d.get('scale', 1):g}"
            if d.get("offset", 0):
                enc += f" + {d['offset']:g}"
        out.append(f"| `{d['id']:04X}` | {d['name']} | {d['bytes']} | {enc} | {d.get('unit', '')} "
                   f"| {_sessions(d['read'])} |")
    routines = desc.get("routine", [])
    if routines:
        out += ["", "| RID | routine | sessions | security level | status record after the status byte |",
                "|---|---|---|---|---|"]
        for r in routines:
            level = f"`{r['security']:02X}`" if "security" in r else "none"
            out.append(f"| `{r['id']:04X}` | {r['name']} | {_sessions(r['sessions'])} | {level} "
                       f"| {', '.join(r.get('results', []))} |")
    out += ["", "| DTC | name | set by |", "|---|---|---|"]
    for d in desc["dtc"]:
        out.append(f"| `{d['number']:06X}` | {d['name']} | {d['monitor']} |")
    obd = desc.get("obd", {})
    if obd:
        what = {0x01: "current data (the PIDs below, and the PIDs-supported ones)", 0x03: "confirmed DTCs",
                0x07: "pending DTCs", 0x0A: "permanent DTCs (warningIndicatorRequested)"}
        out += ["", "| OBD service | answers |", "|---|---|"]
        out += [f"| `{s:02X}` | {what[s]} |" for s in obd["services"]]
        out += ["", "| OBD PID | name | bytes | from DID | encoding |", "|---|---|---|---|---|"]
        for p in obd.get("pid", []):
            if p["kind"] == "gear":
                n, enc = 4, f"A 03, B gear << 4, C D {p['ratio_did']} x 1000"
            else:
                n, enc = p.get("bytes", 1), f"unsigned x {p.get('scale', 1):g}"
            out.append(f"| `{p['id']:02X}` | {p['name']} | {n} | {p['did']} | {enc} |")
    return "\n".join(out)
