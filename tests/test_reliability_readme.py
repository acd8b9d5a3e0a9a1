"""The README's reliability table states, for each row, the bounds the fault campaign asserts
on every run (tests/reliability_bounds.py, used by tests/test_faults_vcan.py), so the table's
one-run figures always come with what is tested. The VM campaign itself checks that the README's
rows and counts are those of a fresh run (test_readme_table_has_this_runs_rows_and_bounds).
"""
from __future__ import annotations

from pathlib import Path

import reliability_bounds

REPO = Path(__file__).resolve().parents[1]


def test_every_readme_row_states_the_bounds_the_campaign_tests():
    rows = reliability_bounds.parse_table(reliability_bounds.readme_table((REPO / "README.md").read_text()))
    assert len(rows) >= 12
    for r in rows:
        assert len(r) == 5, r
        assert r[4] == reliability_bounds.row_bounds(r[0]), r[0]
    # every bounded figure appears in some row
    named = {f for figures in reliability_bounds.ROW_FIGURES.values() for f in figures}
    assert named == set(reliability_bounds.BOUNDS)
