"""The README's two tables about the frames state what dbc/dct.dbc says, read with cantools:
the message table (names, senders, cycle times; "event" for a message without a cycle) and
the E2E parameter table (the attribute defaults, `BA_DEF_DEF_`). The "what" and "why"
columns are prose; every name, sender and number is checked, so the README cannot drift
from the DBC.
"""
from __future__ import annotations

import re
from pathlib import Path

import markdown_tables
from dct_tools import load_db

REPO = Path(__file__).resolve().parents[1]


def table(header: str) -> list[list[str]]:
    return markdown_tables.parse_table((REPO / "README.md").read_text(), header)


def names(cell: str) -> list[str]:
    return re.findall(r"`([A-Za-z0-9_]+)`", cell)


def test_message_table_matches_the_dbc():
    db = load_db()
    seen = []
    for row in table("| message | sender | cycle | what |"):
        msgs, senders = names(row[0]), [s.strip() for s in row[1].split(",")]
        assert msgs, row
        # one sender per message, or one for all
        assert len(senders) in (1, len(msgs)), row
        for i, name in enumerate(msgs):
            m = db.get_message_by_name(name)
            assert m.senders == [senders[i if len(senders) > 1 else 0]], (name, m.senders, row[1])
            cycle = f"{m.cycle_time} ms" if m.cycle_time else "event"
            assert row[2] == cycle, (name, cycle, row[2])
            seen.append(name)
    assert sorted(seen) == sorted(m.name for m in db.messages if not m.name.startswith("DIAG_")), \
        "every message but the diagnostic ones (their own section) is in the table once"


def test_e2e_parameter_table_matches_the_dbc_defaults():
    defaults = {k: v.default_value for k, v in load_db().dbc.attribute_definitions.items()}
    checked = []
    for row in table("| attribute | value | why |"):
        attrs, values = names(row[0]), [int(v) for v in row[1].split(",")]
        assert len(attrs) == len(values), row
        for a, v in zip(attrs, values):
            assert defaults[a] == v, (a, defaults[a], v)
            checked.append(a)
    params = [k for k in defaults if k.startswith("E2E_") and k not in ("E2E_DataID", "E2E_Profile")]
    assert sorted(checked) == sorted(params)
