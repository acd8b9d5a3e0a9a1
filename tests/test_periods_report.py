"""tests/periods_report.py (tools/bench-periods, issue 15 part 4) on written logs: the common
window, the ratios to the broadcast-manager reference, the verdict on the judged messages and
the CPU use from two /proc samples. The bench's figures come from the VM; here every figure is
known because the log is made up."""
from __future__ import annotations

from pathlib import Path

import pytest

import periods_report as pr
from markdown_tables import parse_table
from dct_tools import candump, load_db
from dct_tools.reference import DEFAULT_ID

DB = load_db()
ID = {m.name: m.frame_id for m in DB.messages}


def stream(frame_id: int, start: float, end: float, period: float, late: dict[int, float] | None = None):
    """Frames every `period` s from `start` to `end`; frame k of `late` comes that many s late."""
    late = late or {}
    out, k = [], 0
    while start + k * period <= end + 1e-9:
        out.append(candump.Frame(start + k * period + late.get(k, 0.0), "vcan0", frame_id, False, bytes(8)))
        k += 1
    return out


def bus(tcu_late: dict[int, float] | None = None, ref_late: dict[int, float] | None = None):
    frames = stream(DEFAULT_ID, 0.0, 12.0, 0.010, ref_late)
    frames += stream(ID["TCU_ClutchCmd"], 1.0, 11.0, 0.010, tcu_late)
    frames += stream(ID["ACT1_Status"], 0.5, 11.5, 0.010)
    frames += stream(ID["TCU_GearCmd"], 1.0, 11.0, 0.020)
    return sorted(frames, key=lambda f: f.timestamp)


def by_name(msgs):
    return {m.name: m for m in msgs}


def test_the_window_starts_after_the_last_stream_and_ends_with_the_first():
    # A TCU frame 3 ms late in its start-up (before 1 s + SKIP_S) must not count; one at 5 s must.
    ref, msgs = pr.window_periods(bus(tcu_late={50: 0.003, 400: 0.003}), DB)
    tcu = by_name(msgs)["TCU_ClutchCmd"]
    assert tcu.max_gap_ms == pytest.approx(13.0, abs=1e-6)
    # window 3.0 s .. 11.0 s: 801 frames of each 10 ms stream, reference included
    assert ref.count == tcu.count == 801
    assert by_name(msgs)["ACT1_Status"].count == 801
    assert ref.median_ms == pytest.approx(10.0, abs=1e-6)
    ref, msgs = pr.window_periods(bus(tcu_late={50: 0.003}), DB)
    assert by_name(msgs)["TCU_ClutchCmd"].max_gap_ms == pytest.approx(10.0, abs=1e-6)


def test_no_reference_is_an_error_that_says_how_to_get_one():
    frames = [f for f in bus() if f.arbitration_id != DEFAULT_ID]
    with pytest.raises(ValueError, match="DCT_E2E_REFERENCE=1"):
        pr.window_periods(frames, DB)


def write_run(tmp_path: Path, frames, cpu_start: str = "", cpu_end: str = "") -> Path:
    run = tmp_path / "run"
    run.mkdir(parents=True)
    (run / "bus.log").write_text("".join(f"({f.timestamp:.6f}) {f.channel} {f.arbitration_id:03X}#{f.data.hex().upper()}\n"
                                         for f in frames))
    (run / "cpu.start").write_text(cpu_start)
    (run / "cpu.end").write_text(cpu_end)
    return run


def test_a_judged_message_later_than_the_reference_fails_the_run(tmp_path):
    # reference's largest gap 11 ms, the TCU's 12 ms: ratio 12/11 > 1
    run = write_run(tmp_path, bus(tcu_late={500: 0.002}, ref_late={600: 0.001}))
    lines, ok = pr.run_lines("t", run)
    assert not ok
    row = next(line for line in lines if line.startswith("| TCU_ClutchCmd"))
    assert row.split("|")[-2].strip() == f"{12 / 11:.3f}"


def test_a_20_ms_message_is_judged_against_twice_the_reference_and_unjudged_rows_never_fail(tmp_path):
    # TCU_GearCmd (20 ms, not judged) 8 ms late: its row shows the ratio, the run still passes
    frames = [f for f in bus(ref_late={600: 0.001}) if f.arbitration_id != ID["TCU_GearCmd"]]
    frames += stream(ID["TCU_GearCmd"], 1.0, 11.0, 0.020, {300: 0.008})
    run = write_run(tmp_path, sorted(frames, key=lambda f: f.timestamp))
    lines, ok = pr.run_lines("t", run)
    assert ok
    row = next(line for line in lines if line.startswith("| TCU_GearCmd"))
    cells = [c.strip() for c in row.split("|")[1:-1]]
    assert cells[4] == "28.000"
    assert cells[6] == f"{28 / 22:.3f}"


def test_cpu_use_is_cpu_time_over_uptime_between_the_samples(tmp_path):
    run = write_run(tmp_path, bus(), "plant 1.000 100.00 12\ntcu 0.500 100.00 15\n",
                    "plant 1.330 110.00 12\ntcu 0.620 110.00 17\ngone 9.0 110.00 0\n")
    use = pr.cpu_use(run)
    assert {n: u.per_cent for n, u in use.items()} == pytest.approx({"plant": 3.3, "tcu": 1.2})
    assert {n: u.major_faults for n, u in use.items()} == {"plant": 0, "tcu": 2}
    lines, ok = pr.run_lines("t", run)
    assert ok
    assert any("plant 3.3 %, tcu 1.2 %; major page faults in that time: plant 0, tcu 2." in line for line in lines)


def test_main_exits_1_when_a_run_has_no_figures(tmp_path, capsys):
    assert pr.main([str(tmp_path / "missing"), "nothing"]) == 1
    assert "nothing: no figures" in capsys.readouterr().out
    assert pr.main([]) == 2


def test_the_bench_passes_on_one_punctual_run_and_a_host_clock_plant_within_1_per_cent(tmp_path, capsys):
    late = write_run(tmp_path / "a", bus(tcu_late={500: 0.002}))
    punctual = write_run(tmp_path / "b", bus(ref_late={600: 0.001}))
    host = write_run(tmp_path / "c", bus())
    (host / "tcu.events").write_text('{"event":"PhaseChanged","phase":"End","gear_target":2,"t":7.92}\n')
    assert pr.main(["--bench", str(late), "late", str(punctual), "punctual", str(host), "host"]) == 0
    out = capsys.readouterr().out
    assert "in 1 of 2 runs on the instruction-count clock" in out
    assert "the 1 -> 2 upshift reached its end phase 7.92 s after the TCU started" in out
    row = next(line for line in out.splitlines() if line.startswith("| late |"))
    assert "10.000 / 12.000 (1.000, 1.200)" in row
    assert pr.main(["--bench", str(late), "late", str(host), "host"]) == 1


def test_a_plant_median_1_5_per_cent_off_its_cycle_fails_the_host_clock_run(tmp_path, capsys):
    frames = [f for f in bus() if f.arbitration_id != ID["ACT1_Status"]]
    frames += stream(ID["ACT1_Status"], 0.5, 11.5, 0.01015)
    host = write_run(tmp_path / "h", sorted(frames, key=lambda f: f.timestamp))
    ok, said = pr.plant_medians_hold(pr.window_periods(frames, DB)[1], DB)
    assert not ok and "no, ACT1_Status" in said[0]
    (host / "tcu.events").write_text('{"event":"PhaseChanged","phase":"Fill","gear_target":2,"t":7.5}\n')
    punctual = write_run(tmp_path / "p", bus())
    assert pr.main(["--bench", str(punctual), "p", str(host), "host"]) == 1
    assert "the 1 -> 2 upshift did not happen" in capsys.readouterr().out


README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_readme_figures_of_bench_periods_agree_with_their_own_table():
    """The README's bench-periods block is one run's output (a timing bench, not regenerated by a
    test): here its ratios are recomputed from its figures, and its verdict from its rows, so a
    hand-edited or half-updated block fails."""
    text = README.read_text()
    block = text[text.index("<!-- bench-periods:"):text.index("<!-- end of bench-periods -->")]
    rows = parse_table(block, "| run |")
    assert len(rows) >= 2, "the summary has no runs"

    def pair(cell: str) -> tuple[float, float]:
        a, b = cell.split(" (")[0].split(" / ")
        return float(a), float(b)

    passed = 0
    for row in rows:
        ref = pair(row[1])
        ok = True
        for cell in row[2:2 + len(pr.JUDGED)]:
            fig = pair(cell)
            ratios = [float(x) for x in cell.split(" (")[1].rstrip(")").split(", ")]
            for f, r, got in zip(fig, ref, ratios):
                assert got == pytest.approx(f / r, abs=0.0015), (row[0], cell)
                ok &= f <= r
        if row[0].startswith("instruction-count"):
            passed += ok
    runs = sum(r[0].startswith("instruction-count") for r in rows)
    assert f"in {passed} of {runs} runs on the instruction-count clock" in block
