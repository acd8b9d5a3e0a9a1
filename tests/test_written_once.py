"""Each gear ratio, final drive and kiss point is written once: in vehicle/dct250.toml.

The TCU's calibration and the plant's physics both read that profile (dct-vehicle); a
second copy anywhere in code, config, scripts or tests would be a value that can drift.
Searched: every tracked file of the repository but the profile itself, the crate that
reads it (vehicle/, whose tests check the file), Markdown prose (README figures and the
model notes quote the numbers as documentation) and Cargo.lock. A number counts when
it stands alone as a token (a ratio r, not 1r); kiss points only on lines that speak of
a kiss point, since small round numbers are everywhere else.
"""
from __future__ import annotations

import re
import subprocess
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PROFILE = REPO / "vehicle" / "dct250.toml"
SKIP_PREFIXES = ("vehicle/",)
SKIP_SUFFIXES = (".md", ".lock", ".png")


def _literals(x: float) -> list[str]:
    s = repr(float(x))
    forms = {s}
    if s.endswith(".0"):
        forms.add(s[:-2] + ".0")
    return sorted(forms)


def _tracked() -> list[Path]:
    out = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True).stdout
    return [REPO / p for p in out.splitlines()
            if not p.startswith(SKIP_PREFIXES) and not p.endswith(SKIP_SUFFIXES)]


def _hits(values: list[float], files: list[Path], line_filter=None) -> list[str]:
    pats = [re.compile(r"(?<![\d.])" + re.escape(lit) + r"(?![\d])") for v in values for lit in _literals(v)]
    hits = []
    for f in files:
        try:
            text = f.read_text(errors="strict")
        except (UnicodeDecodeError, OSError):
            continue
        for n, line in enumerate(text.splitlines(), 1):
            if line_filter and not line_filter(line):
                continue
            for p in pats:
                if p.search(line):
                    where = f.relative_to(REPO) if f.is_relative_to(REPO) else f
                    hits.append(f"{where}:{n}: {line.strip()}")
                    break
    return hits


def profile() -> dict:
    return tomllib.loads(PROFILE.read_text())


def test_gear_ratios_and_final_drives_are_written_only_in_the_profile():
    g = profile()["gearbox"]
    hits = _hits(list(g["ratios"]) + list(g["final_drives"]), _tracked())
    assert not hits, "written again outside vehicle/dct250.toml:\n" + "\n".join(hits)


def test_kiss_points_are_written_only_in_the_profile():
    a = profile()["actuator"]
    kisses = [a[k]["kiss_angle_rad"] for k in a]
    hits = _hits(kisses, _tracked(), line_filter=lambda line: "kiss" in line.lower())
    assert not hits, "written again outside vehicle/dct250.toml:\n" + "\n".join(hits)


def test_the_check_finds_a_planted_copy(tmp_path):
    g, a = profile()["gearbox"], profile()["actuator"]
    r, k = repr(float(g["ratios"][0])), repr(float(a["force_aided"]["kiss_angle_rad"]))
    planted = tmp_path / "x.rs"
    # One copy of each: a ratio, and a kiss point on a kiss line; near misses do not count.
    planted.write_text(f"let r = [{r}, 2.0];\nlet k = 1{r};\nkiss_angle_rad: {k},\nlet y = {k};\n")
    assert len(_hits(list(g["ratios"]), [planted])) == 1
    found = _hits([a["force_aided"]["kiss_angle_rad"]], [planted], lambda line: "kiss" in line.lower())
    assert len(found) == 1 and "kiss_angle_rad" in found[0]
