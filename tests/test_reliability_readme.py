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


def test_a_bound_broken_fails_its_sections_test():
    """Each bound's failure carries the prefix its section's test in test_faults_vcan.py selects
    (plant, TCU, link): a broken bound must fail a test, not only be printed."""
    prefixes = {"plant_kill": "plant", "tcu_kill": "TCU", "link": "link"}
    result = {s: {n: 1e6 for (s2, n) in reliability_bounds.BOUNDS if s2 == s} for s in prefixes}
    fails = reliability_bounds.violations(result)
    assert len(fails) == len(reliability_bounds.BOUNDS)
    for (section, name) in reliability_bounds.BOUNDS:
        assert any(f.startswith(prefixes[section]) and name in f for f in fails), (section, name, fails)
