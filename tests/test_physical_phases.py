"""The upshift's inertia phase measured from the plant's physics, two ways that share no code:
`dct-paper shift` (sim/src/paper.rs `Trace::physical_phases`, the models' own speeds every 1 ms)
and `dct_tools.upshift_check` on the candump log of the same closed loop (`dct-sim`, the speeds
as the bus carries them: ENG_Speed and DCT_InputSpeed2, quantised, every 10 ms). The vcan0
end-to-end test compares the bus's figure with the closed loop's (tests/test_e2e_vcan.py).

Needs target/release/dct-sim and dct-paper (`cargo build --release --bins`).
"""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

from dct_tools import candump, load_db, upshift_check

REPO = Path(__file__).resolve().parents[1]
BIN = REPO / "target" / "release"


def test_inertia_phase_from_the_bus_matches_the_models_within_one_cycle(tmp_path):
    run = subprocess.run([str(BIN / "dct-paper"), "shift", "--out", str(tmp_path / "fig")],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    m = re.search(r"from the physics \(with spring\): .*inertia phase ([0-9.]+) s \(slip reversal at ([0-9.]+) s "
                  r"to synchronisation at ([0-9.]+) s\)", run.stdout + run.stderr)
    assert m, run.stdout + run.stderr
    model_ms, reversal, sync = (float(x) for x in m.groups())
    model_ms *= 1e3
    log = tmp_path / "closed_loop.log"
    sim = subprocess.run([str(BIN / "dct-sim"), "--duration", "9", "--out", str(log)],
                         capture_output=True, text=True, timeout=120)
    assert sim.returncode == 0, sim.stderr
    frames, _ = candump.read_log(log)
    u = upshift_check.analyse(load_db(), frames, upshift_check.Options(skip_start=0.0))["upshift"]
    assert u.passed, u.failures
    bus = u.data
    print(f"inertia phase from the physics: models {model_ms:.0f} ms ({reversal:.3f} to {sync:.3f} s), "
          f"bus {bus['inertia_from_slip_ms']:.0f} ms ({bus['slip_reversal_s']:.3f} to {bus['sync_s']:.3f} s); "
          f"the TCU's Inertia phase {bus['phase_ms']['Inertia']:.0f} ms")
    # One 10 ms cycle at each end: the bus samples the same speeds every 10 ms.
    assert abs(bus["slip_reversal_s"] - reversal) <= 0.010
    assert abs(bus["sync_s"] - sync) <= 0.010
    assert abs(bus["inertia_from_slip_ms"] - model_ms) <= 20.0
