"""canplayer round trip on a real vcan0 (issue 5): only the DRV_Inputs frames of a
recorded run, played back with canplayer (can-utils) into fresh `plant` and `tcu`
processes, reproduce that run's gear sequence. The run: tools/scenarios/kickdown.yaml
(launch, upshifts, a kick-down, upshifts again) with dct-replay in real time; all in
the VM (tools/with-vcan0, tests/canplayer_vcan.sh). Logs: out/canplayer/.
"""
from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from dct_tools import candump, load_db

REPO = Path(__file__).resolve().parents[1]
OUT = Path(os.environ.get("DCT_CANPLAYER_OUT", REPO / "out" / "canplayer"))


def gear_sequence(path: Path) -> list[int]:
    db = load_db()
    st = db.get_message_by_name("TCU_Status")
    drv = db.get_message_by_name("DRV_Inputs").frame_id
    neutral = st.get_signal_by_name("TCU_GearActual").choice_to_number("None")
    frames, _ = candump.read_log(path)
    end = max(f.timestamp for f in frames if f.arbitration_id == drv)  # the driver's timeline only
    seq: list[int] = []
    for f in frames:
        if f.arbitration_id == st.frame_id and len(f.data) == st.length and f.timestamp <= end:
            g = int(st.decode(f.data, decode_choices=False)["TCU_GearActual"])
            if g != neutral and (not seq or seq[-1] != g):
                seq.append(g)
    return seq


@pytest.fixture(scope="module")
def logs():
    for b in ("tcu", "plant"):
        assert (REPO / "target" / "release" / b).exists(), "build first (cargo build --release --bins)"
    # the VM's own timeout (840 s) first, so qemu is gone when this one gives up
    run = subprocess.run([str(REPO / "tools" / "with-vcan0"), "--timeout", "840", "--",
                          str(REPO / "tests" / "canplayer_vcan.sh"), str(OUT)],
                         cwd=REPO, capture_output=True, text=True, timeout=900)
    print(run.stdout)
    print(run.stderr[-3000:])
    assert run.returncode == 0, run.stderr[-2000:]
    return OUT / "original.log", OUT / "replayed.log"


@pytest.mark.vcan
def test_canplayer_replay_of_the_driver_reproduces_the_gear_sequence(logs):
    original, replayed = logs
    a, b = gear_sequence(original), gear_sequence(replayed)
    print(f"gears: original {a}, canplayer {b}")
    assert len(a) >= 4, f"the original run shifted too little to compare: {a}"
    assert b == a
