"""The report of tools/host-clock-figures: reads the end-to-end run's and the fault campaign's
files from a VM on the host clock, prints the distributions and writes OUT/figures.md.

The same analyses as the gating tests (dct_tools.upshift_check; tests/test_faults_vcan.py's
campaign analysis and its bounds), so the two sets of figures (instruction-count clock in CI,
host clock here) mean the same. Nothing here fails on a figure: a failed check is reported.
    host_clock_report.py OUT E2E_RC FAULTS_RC DRIVE_S [ICOUNT_RC]
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import reliability_bounds  # noqa: E402
import test_faults_vcan as campaign  # noqa: E402

from dct_tools import candump, load_db, upshift_check  # noqa: E402


def e2e_figures(out: Path, skip_s: float) -> dict:
    """Periods, timeouts with no fault injected and bus-wide silences of one end-to-end run."""
    db = load_db()
    frames, _ = candump.read_log(out / "bus.log")
    drv = db.get_message_by_name("DRV_Inputs").frame_id
    end = max(f.timestamp for f in frames if f.arbitration_id == drv)
    frames = [f for f in frames if f.timestamp <= end]
    res = upshift_check.analyse(db, frames, upshift_check.Options(skip_start=skip_s))
    periods = {r.data["message"]: r.data for r in res["periods"]}
    counts = {}
    for diag, sig in (("TCU_Diag", "TCU_Diag_Timeouts"), ("PLANT_Diag", "PLANT_Diag_Timeouts")):
        m = db.get_message_by_name(diag)
        vals = [(f.timestamp, db.decode_message(m.frame_id, f.data)[sig]) for f in frames if f.arbitration_id == m.frame_id]
        t0 = vals[0][0] + skip_s if vals else 0.0
        judged = [v for t, v in vals if t >= t0]
        counts[diag] = (int(judged[-1] - judged[0]) if judged else None, (vals[-1][0] - t0) if vals else 0.0)
    ts = sorted(f.timestamp for f in frames)
    start = ts[0] + skip_s
    silences = [b - a for a, b in zip(ts, ts[1:]) if a >= start]
    return {"periods": periods, "upshift": res["upshift"].passed, "pass": res["pass"], "timeouts": counts,
            "failures": upshift_check.failures(res), "silence_ms": 1e3 * max(silences, default=0.0),
            "silences_over_30ms": sum(1 for s in silences if s > 0.030)}


def e2e_lines(runs: list[tuple[str, dict]], skip_s: float) -> list[str]:
    head = "| message | cycle [ms] | " + " | ".join(f"{name}: median / p99 / largest gap [ms]" for name, _ in runs) + " |"
    lines = [f"End-to-end run (tests/e2e_vcan.sh), periods after the first {skip_s:g} s:", "", head,
             "|---|---|" + "---|" * len(runs)]
    for msg, d0 in runs[0][1]["periods"].items():
        cells = []
        for _, e in runs:
            d = e["periods"].get(msg)
            cells.append("n/a" if d is None else f"{d['median_ms']:.2f} / {d['p99_ms']:.2f} / {d['max_gap_ms']:.1f}")
        lines.append(f"| {msg} | {d0['cycle_ms']} | " + " | ".join(cells) + " |")
    lines.append("")
    for name, e in runs:
        parts = []
        for diag, (n, span) in e["timeouts"].items():
            per_h = f"{n / span * 3600:.0f} per hour" if n is not None and span > 0 else "n/a"
            parts.append(f"{diag}_Timeouts +{n} in {span:.0f} s ({per_h})")
        checks = "all pass" if e["pass"] else f"{len(e['failures'])} fail, e.g. {e['failures'][0]}"
        lines.append(f"- {name}: {'; '.join(parts)} with no fault injected; longest bus-wide silence "
                     f"{e['silence_ms']:.1f} ms ({e['silences_over_30ms']} over 30 ms); the 1 -> 2 upshift "
                     f"{'passed' if e['upshift'] else 'FAILED'}; the CI checks on the log: {checks}")
    lines.append("")
    return lines


def main(argv: list[str]) -> int:
    out, e2e_rc, faults_rc, drive_s = Path(argv[0]), int(argv[1]), int(argv[2]), float(argv[3])
    icount_rc = int(argv[4]) if len(argv) > 4 else None
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    lines = [f"Commit {commit}, `tools/host-clock-figures`: {drive_s:g} s of driving, end-to-end exit statuses: "
             f"instruction-count clock {icount_rc}, host clock {e2e_rc}; fault campaign on the host clock {faults_rc}.", ""]
    ok = True
    skip = 2.0
    runs = [(name, e2e_figures(out / d, skip)) for name, d in (("instruction-count clock", "e2e-icount"),
                                                                ("host clock", "e2e"))
            if (out / d / "bus.log").exists()]
    if runs:
        lines += e2e_lines(runs, skip)
    if not any(name == "host clock" for name, _ in runs):
        ok = False
        lines.append("End-to-end run on the host clock: no log (see e2e.err).")
    if (out / "faults" / "bus.log").exists():
        c = campaign.load(out / "faults")
        try:
            r = campaign.analyse(c)
            r["inject_status"] = campaign.analyse_status_injection(c, r)
            p2, p3 = r.get("plant_kill", {}), r.get("tcu_kill", {})
            f = lambda v: "n/a" if v is None else f"{v:.1f} ms"  # noqa: E731
            # The bounds every CI run is held to (the reliability table's), beside these.
            hi = lambda section, name: f"{reliability_bounds.BOUNDS[(section, name)][1]:g} ms"  # noqa: E731
            lines += ["Fault campaign on the host clock (tests/faults_vcan.sh):", "",
                      f"- `kill -9` plant: both clutches Open {f(p2.get('safe_ms'))} after its last frame "
                      f"(bound {hi('plant_kill', 'safe_ms')}); healed {f(p2.get('heal_ms'))} after its restart",
                      f"- `kill -9` TCU: the plant releases {f(p3.get('react_ms'))} after the last command "
                      f"(bound {hi('tcu_kill', 'react_ms')}), "
                      f"both under 50 N at {f(p3.get('released_ms'))} (bound {hi('tcu_kill', 'released_ms')})",
                      "- flood: " + "; ".join(f"{n} median {v[0]:.2f} ms, largest gap {v[1]:.1f} ms"
                                              for n, v in r.get("flood", {}).get("periods", {}).items()),
                      f"- the campaign's checks: {len(r['failures']) + len(r['period_failures'])} failed"
                      + (": " + "; ".join((r["failures"] + r["period_failures"])[:8]) if r["failures"] or r["period_failures"] else ""),
                      ""]
        except (AssertionError, KeyError, ValueError, IndexError) as exc:
            lines.append(f"Fault campaign: the analysis stopped: {exc!r}")
    else:
        ok = False
        lines.append("Fault campaign: no log (see faults.err).")
    text = "\n".join(lines)
    (out / "figures.md").write_text(text + "\n")
    print(text)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
