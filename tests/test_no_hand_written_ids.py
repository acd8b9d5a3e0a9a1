"""No frame ID and no value-table number written by hand in tests/ or tools/: they come from dbc/dct.dbc.

Why: the DBC is the one source of frame layouts.  A test or tool that writes
``0x120`` or compares ``TCU_ShiftPhase`` with ``0`` silently keeps the old
meaning when the matrix changes (the fault campaign's hand-written ID list
did miss ACT_Power that way).  Code takes ``db.get_message_by_name(NAME).frame_id``
and choice names (cantools ``choices`` / ``NamedSignalValue``,
``dct_tools.analysis.choice_value``) instead.

What is scanned: every text file under tests/ and tools/ with the suffix .py,
.sh, .yaml, .yml, .md, .toml or no suffix (the shell scripts), except
virtualenvs, caches, build output and this file; comments and docstrings too
(a number in a comment goes stale the same way).

What it catches, for every message of the DBC (frame ID ``I``):
  * ``I`` in hex with a ``0x`` prefix, any case, any leading zeros (``0x120``, ``0X0120``);
  * candump/cansend forms: ``120#``, ``120##`` (FD), ``00000120#`` and candump's
    filter ``120:7FF`` (``I`` in hex, 3 or 8 digits, any case);
  * ``I`` in decimal (``288``) on a line that also says ``arbitration_id``,
    ``frame_id``, ``can_id``, ``msg_id``, ``CAN ID``/``ID``/``id`` as a word, ``BO_``
    or ``E2E_DataID`` (without such a word a decimal number is too often
    something else: 256 bytes, 800 rpm);
and, for every signal with a value table (``VAL_``):
  * the signal's name followed, within a few closing quotes/brackets, by
    ``==``, ``!=``, ``=``, ``:``, ``<``, ``>``, ``<=``, ``>=`` or ``in (``/``in [``/``in {``
    and a bare integer (decimal or 0x hex) that is one of the table's raw values
    (``v["TCU_ShiftPhase"] == 0``, ``{"DRV_Selector": 3}``, ``TCU_GearActual=1``,
    ``"TCU_ActiveDtc": 0xC100``), and the mirrored ``0 == ...["TCU_ShiftPhase"]``.

What it cannot catch: an ID or raw value that reaches a comparison through a
variable (``OPEN = 0`` ... ``mode == OPEN``, ``g != 0`` where ``g`` holds a gear),
an ID computed (``0x100 + 0x20``) or written in decimal without one of the words
above, a hex ID without ``0x`` outside the candump forms (``int("120", 16)``),
bit positions and masks of signals (``data[1] & 0x0F``), and anything in files
of other types.  Those are left to review.

Allowed (``ALLOW``): a short list of (file, the exact text of the hit, reason),
each a documented exception; an entry that no longer matches fails too, so the
list cannot rot.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from dct_tools import load_db

REPO = Path(__file__).resolve().parents[1]
ROOTS = ("tests", "tools")
SUFFIXES = {".py", ".sh", ".yaml", ".yml", ".md", ".toml", ""}
SKIP_DIRS = {".venv", "venv", "__pycache__", ".pytest_cache", "build", "dist", "out", "target", ".git"}
SELF = Path(__file__).resolve()

#: (path relative to the repo, the matched text, reason).
ALLOW: list[tuple[str, str, str]] = [
]

ID_WORDS = re.compile(r"arbitration_id|frame_id|can_id|msg_id|\bCAN ID\b|\bID\b|\bid\b|\bBO_\b|E2E_DataID")
OPS = r"(?:==|!=|<=|>=|=|:|<|>)"
INT = r"(0[xX][0-9A-Fa-f]+|\d+)(?![\w.])"


def _int(text: str) -> int:
    return int(text, 16) if text[:2] in ("0x", "0X") else int(text)


def rules(db) -> list[tuple[re.Pattern[str], str, set[int] | None]]:
    """(pattern, what it means, raw values a captured integer must be one of, or None)."""
    out: list[tuple[re.Pattern[str], str, set[int] | None]] = []
    for m in db.messages:
        h = f"{m.frame_id:X}"
        what = f"frame ID of {m.name}"
        out.append((re.compile(rf"(?<![\w.])0[xX]0*{h}(?![\w.])", re.I), what, None))
        out.append((re.compile(rf"(?<![\w.#])(?:{h:0>3}|{h:0>8})(?:##?|:[0-9A-Fa-f]{{3,8}}\b)", re.I), what, None))
        out.append((re.compile(rf"(?<![\w.]){m.frame_id}(?![\w.])"), what + " (decimal, next to an ID word)", {-1}))
    for m in db.messages:
        for s in m.signals:
            if not s.choices:
                continue
            raw = {int(k) for k in s.choices}
            what = f"raw value of {s.name} (value table)"
            out.append((re.compile(rf"\b{s.name}\b[\"'\]\)]*\s*{OPS}\s*{INT}"), what, raw))
            out.append((re.compile(rf"\b{s.name}\b[\"'\]\)]*\s+(?:not\s+)?in\s*[\(\[\{{]\s*{INT}"), what, raw))
            out.append((re.compile(rf"(?<![\w.]){INT}\s*(?:==|!=)\s*[\w.\[\]\"'()]*\b{s.name}\b"), what, raw))
    return out


def source_files(roots: list[Path]) -> list[Path]:
    files = []
    for root in roots:
        for p in sorted(root.rglob("*")):
            if not p.is_file() or any(part in SKIP_DIRS or part.endswith(".egg-info") for part in p.parts):
                continue
            if p.suffix not in SUFFIXES or p.resolve() == SELF:
                continue
            files.append(p)
    return files


def scan(db, files: list[Path], base: Path = REPO) -> list[tuple[str, int, str, str]]:
    """Every hit as (path relative to base, line number, matched text, what it is)."""
    hits = []
    compiled = rules(db)
    for path in files:
        try:
            text = path.read_text(encoding="utf-8")
        except (UnicodeDecodeError, OSError):
            continue  # binary: not source
        rel = str(path.relative_to(base)) if path.is_relative_to(base) else str(path)
        for lineno, line in enumerate(text.splitlines(), start=1):
            id_line = bool(ID_WORDS.search(line))
            for pat, what, raw in compiled:
                for mt in pat.finditer(line):
                    if raw == {-1}:  # decimal frame ID: only next to an ID word
                        if not id_line:
                            continue
                    elif raw is not None and _int(mt.group(1)) not in raw:
                        continue
                    hits.append((rel, lineno, mt.group(0), what))
    return hits


@pytest.fixture(scope="module")
def db():
    return load_db()


def assert_clean(db, files: list[Path], base: Path = REPO, allow: list[tuple[str, str, str]] = ALLOW) -> None:
    """Fails with file:line: text: what, for each hit that ALLOW does not list (and for stale entries)."""
    hits = scan(db, files, base)
    allowed = {(f, t) for f, t, _ in allow}
    bad = [h for h in hits if (h[0], h[2]) not in allowed]
    assert not bad, "take these from dbc/dct.dbc (message by name, choice names) or add a documented ALLOW entry:\n" + \
        "\n".join(f"{f}:{n}: {t!r}: {w}" for f, n, t, w in bad)
    stale = sorted(allowed - {(h[0], h[2]) for h in hits})
    assert not stale, f"ALLOW entries that match nothing any more: {stale}"


def test_no_frame_id_or_value_table_number_written_by_hand(db):
    assert_clean(db, source_files([REPO / r for r in ROOTS]))


def test_the_scan_covers_the_trees(db):
    files = {str(p.relative_to(REPO)) for p in source_files([REPO / r for r in ROOTS])}
    for expected in ("tests/test_faults_vcan.py", "tools/dct_tools/analysis.py", "tests/vcan-common.sh", "tools/with-vcan0"):
        assert expected in files
    assert not any(".venv" in f or "__pycache__" in f for f in files)


PLANTED = '''\
import can
ok = 0x1200 + 0x12 + 256  # no hit: 0x1200 is no frame's, and a decimal alone is not taken for one
a = msg.arbitration_id == 0x120
b = "(1.0) vcan0 1a0#00 and 120#0011 and 00000111##1 and 110:7FF"
c = dict(arbitration_id=544)
d = v["TCU_ShiftPhase"] == 0
e = {"DRV_Selector": 3, "DRV_ThrottlePedal": 25}
f = "TCU_ActiveDtc": 0xC100
g = 2 != s["TCU_C1_Mode"]
h = r["TCU_GearActual"] in (1, 2)
i = v["TCU_ShiftPhase"] == 9  # not a raw value of the table: no hit
'''


def test_catches_planted_violations(db, tmp_path):
    p = tmp_path / "planted.py"
    p.write_text(PLANTED)
    hits = scan(db, [p], base=tmp_path)
    got = sorted({(n, t) for _, n, t, _ in hits})
    assert got == [
        (3, "0x120"),
        (4, "00000111##"), (4, "110:7FF"), (4, "120#"),
        (5, "544"),
        (6, 'TCU_ShiftPhase"] == 0'),
        (7, 'DRV_Selector": 3'),
        (8, 'TCU_ActiveDtc": 0xC100'),
        (9, '2 != s["TCU_C1_Mode'),
        (10, 'TCU_GearActual"] in (1'),
    ], got
    assert all(f == "planted.py" for f, *_ in hits)
    # and the check fails on them, naming file:line
    with pytest.raises(AssertionError, match=r"planted\.py:3: '0x120': frame ID of TCU_Status") as err:
        assert_clean(db, [p], base=tmp_path, allow=[])
    assert str(err.value).count("planted.py:") == len(hits) == 10
    # an ALLOW entry silences exactly its hit; one that matches nothing fails as stale
    assert_clean(db, [p], base=tmp_path, allow=[("planted.py", t, "test") for _, _, t, _ in hits])
    with pytest.raises(AssertionError, match="match nothing"):
        assert_clean(db, [p], base=tmp_path, allow=[("planted.py", t, "test") for _, _, t, _ in hits]
                     + [("planted.py", "0x999", "gone")])
