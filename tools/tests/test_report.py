"""dct-report on synthetic logs: shift phases and their durations, jerk, actuator peaks, engine band, CLI."""

from __future__ import annotations

import json
import math

import pytest
import synthlog

from dct_tools import candump, load_db, report


@pytest.fixture(scope="module")
def db():
    return load_db()


def test_shift_and_phase_durations(db):
    a = report.analyse(db, synthlog.make_frames())
    assert a.t0_source == "first DRV_Inputs frame"
    (s,) = a.shifts
    assert (s.from_gear, s.to_gear, s.completed, s.aborted) == (1, 2, True, False)
    assert s.start == pytest.approx(3.0, abs=0.011)
    assert s.gear_changed_at == pytest.approx(3.6, abs=0.011)  # actual = 2 from the End phase
    assert [p.name for p in s.phases] == ["Fill", "Torque", "Inertia", "End"]
    # synthlog: Fill 150, Torque 200, Inertia 250, End 100 ms; TCU_Status comes every 10 ms.
    for name, ms in synthlog.PHASE_LEN.items():
        assert s.phase_durations()[name] == pytest.approx(ms, abs=0.011), name
    assert s.duration == pytest.approx(0.7, abs=0.011)


def test_skipped_phase_and_unfinished_shift(db):
    a = report.analyse(db, synthlog.make_frames(phase_order=("Fill", "Inertia", "End")))
    assert [p.name for p in a.shifts[0].phases] == ["Fill", "Inertia", "End"]
    a = report.analyse(db, synthlog.make_frames(duration=3.3))  # the log ends in the torque phase
    (s,) = a.shifts
    assert not s.completed and s.end is None and s.phases[-1].name == "Torque" and s.phases[-1].duration is None


def _speed_profile(accel):
    """DCT_Status override: vehicle speed from integrating accel(t) [m/s^2], from 5 m/s."""
    state = {"t": 0.0, "v": 5.0}

    def f(t):
        n = 200
        t0 = state["t"]
        for i in range(n):  # fine midpoint integration between frames
            state["v"] += accel(t0 + (t - t0) * (i + 0.5) / n) * (t - t0) / n
        state["t"] = t
        return {"DCT_VehicleSpeed": round(state["v"] * 3.6 / 0.25) * 0.25}  # the DBC's 0.25 km/h steps

    return f


def _ramp_accel(t):
    # 0 -> 2 m/s^2 in 0.2 s at 3.0 s (jerk +10 m/s^3), 2 m/s^2 to 4.0 s, back to 0 by 4.2 s (-10).
    if t < 3.0:
        return 0.0
    if t < 3.2:
        return 10.0 * (t - 3.0)
    if t < 4.0:
        return 2.0
    if t < 4.2:
        return 2.0 - 10.0 * (t - 4.0)
    return 0.0


def test_peak_jerk_of_a_known_jerk(db):
    a = report.analyse(db, synthlog.make_frames(overrides={"DCT_Status": _speed_profile(_ramp_accel)}))
    # 10 m/s^3 for 0.2 s; the 3 Hz zero-phase filter keeps it within about 10 %.
    assert 8.5 <= abs(a.peak_jerk.value) <= 11.0
    assert 2.8 <= a.peak_jerk.at <= 3.4 or 3.8 <= a.peak_jerk.at <= 4.4
    assert a.shifts[0].peak_jerk == pytest.approx(abs(a.peak_jerk.value), rel=0.2)


@pytest.mark.parametrize("accel", [0.2, 1.0, 3.0])
def test_quantisation_alone_gives_almost_no_jerk(db, accel):
    # Constant acceleration: the true jerk is 0, the 0.25 km/h staircase must not read as jerk.
    frames = synthlog.make_frames(overrides={"DCT_Status": _speed_profile(lambda t: accel)})
    a = report.analyse(db, frames)
    inner = [abs(j) for t, j in zip(a.jerk_t, a.jerk) if 1.0 <= t <= 5.0]
    assert max(inner) < 1.0


def test_actuator_peaks_and_engine_band(db):
    def act(n, peak_t, peak):
        return lambda t: {f"ACT{n}_MotorCurrent": peak * math.exp(-((t - peak_t) / 0.05) ** 2)}

    frames = synthlog.make_frames(overrides={
        "ACT1_Status": act(1, 3.2, -7.5),
        "ACT2_Status": act(2, 3.1, 8.0),
        "ACT_Power": lambda t: {"ACT1_ElecPower": 12.0 if 3.30 <= t < 3.32 else -3.0,
                                "ACT2_ElecPower": 45.9 if 3.15 <= t < 3.17 else 1.0},
        # 5000 rpm while in N (before 0.6 s) does not count; in gear 900..3100 rpm.
        "ENG_Status": lambda t: {"ENG_Speed": 5000.0 if t < 0.5 else 900.0 + 2200.0 * min(1.0, t / 5.0)},
    })
    a = report.analyse(db, frames)
    assert a.current[1].value == pytest.approx(-7.5, abs=0.02) and a.current[1].at == pytest.approx(3.2, abs=0.011)
    assert a.current[2].value == pytest.approx(8.0, abs=0.02) and a.current[2].at == pytest.approx(3.1, abs=0.011)
    assert a.power[1].value == pytest.approx(12.0) and a.power[1].at == pytest.approx(3.3, abs=0.011)
    assert a.power[2].value == pytest.approx(45.9) and a.power[2].at == pytest.approx(3.15, abs=0.011)
    lo, hi = a.engine_band
    assert lo == pytest.approx(900.0 + 2200.0 * 0.6 / 5.0, abs=10.0) and hi == pytest.approx(3100.0, abs=10.0)


def test_fault_frames_counted(db):
    frames = synthlog.make_frames(overrides={"TCU_Status": lambda t: {"TCU_FaultActive": int(1.0 <= t < 1.1)}})
    a = report.analyse(db, frames)
    assert a.fault_frames == 10 and a.first_fault_at == pytest.approx(1.0, abs=0.011)


def test_cli_text_json_and_png(tmp_path, capsys):
    log = tmp_path / "run.log"
    candump.write_log(log, synthlog.make_frames())
    png = tmp_path / "fig.png"
    assert report.main([str(log), "--png", str(png), "--shift", "1"]) == 0
    text = capsys.readouterr().out
    assert "#1 Gear1 -> Gear2 at 3.00" in text and "Fill 150 ms" in text
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    assert report.main([str(log), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    (s,) = data["shifts"]
    assert s["from"] == "Gear1" and s["to"] == "Gear2" and s["phase_durations"]["Torque"] == pytest.approx(0.2, abs=0.011)
    assert data["engine_band_rpm"] == [800.0, 2000.0] and data["fault_frames"] == 0


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert report.main([str(tmp_path / "missing.log")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"dct-report: cannot read {tmp_path / 'missing.log'}")
    log = tmp_path / "run.log"
    candump.write_log(log, synthlog.make_frames())
    assert report.main([str(log), "--png", str(tmp_path / "x.png"), "--shift", "3"]) == 2
    assert capsys.readouterr().err.strip() == "dct-report: --shift 3: the log has 1 shifts"
