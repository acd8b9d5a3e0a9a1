"""Markdown tables read back from the README, for the tests that check them against what
produced them (tests/test_readme_dbc_tables.py, the reliability table's tests)."""
from __future__ import annotations


def parse_table(text: str, header: str) -> list[list[str]]:
    """The rows (cells stripped) of the first table in ``text`` whose header line starts with
    ``header``, without the header and its rule."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header))
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip().strip("|").split(" | ")])
    return rows
