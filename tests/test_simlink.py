"""dct_tools.simlink against `dct-sim serve`: what a user gets when the other side goes
wrong. (The whole udsoncan session in lockstep time is tests/test_uds.py's.)"""

from __future__ import annotations

import os
import signal
from pathlib import Path

import can
import isotp
import pytest
from udsoncan.exceptions import TimeoutException

from dct_tools import load_db
from dct_tools.simlink import SimError, SimIsoTpConnection, SimLink

REPO = Path(__file__).resolve().parents[1]
SIM = Path(os.environ.get("DCT_SIM", REPO / "target" / "release" / "dct-sim"))


@pytest.fixture
def link():
    if not os.access(SIM, os.X_OK):
        pytest.skip(f"{SIM} not built (cargo build --release --bins, or set DCT_SIM)")
    link = SimLink(SIM)
    yield link
    link.close()


def test_virtual_time_advances_by_steps_and_the_cores_frames_carry_it(link):
    heard = []
    link.listen(heard.append)
    link.sleep(0.1)
    assert link.now == pytest.approx(0.1)
    assert heard and all(0.0 <= m.timestamp <= 0.1 + 1e-9 for m in heard)
    # The TCU's TCU_ClutchCmd every 10 ms: 0, 10, .., 100 ms.
    cmd_id = load_db().get_message_by_name("TCU_ClutchCmd").frame_id
    cmd = [m.timestamp for m in heard if m.arbitration_id == cmd_id]
    assert cmd == pytest.approx([k / 100 for k in range(11)])


def test_a_frame_the_bus_cannot_carry_is_refused_with_the_reason(link):
    link.send(can.Message(arbitration_id=0x800, is_extended_id=False, data=b"\x00"))
    with pytest.raises(SimError, match="over 11 bits"):
        link.step()
    # Nothing changed: the link goes on.
    link.step()
    assert link.now == pytest.approx(0.01)


def test_no_answer_is_udsoncan_s_timeout_in_virtual_time(link):
    # A functional request for a service the TCU lacks goes unanswered (ISO 14229-1):
    # the wait ends after 0.5 s of virtual time.
    db = load_db()
    addr = isotp.Address(isotp.AddressingMode.Normal_11bits, txid=db.get_message_by_name("DIAG_FunctionalReq").frame_id,
                         rxid=db.get_message_by_name("DIAG_TcuPhysResp").frame_id)
    conn = SimIsoTpConnection(link, addr)
    conn.open()
    conn.send(bytes([0x23, 0x14, 0xFF, 0x00]))
    with pytest.raises(TimeoutException):
        conn.wait_frame(timeout=0.5, exception=True)
    assert link.now == pytest.approx(0.5)


def test_a_dead_dct_sim_is_an_error_naming_its_status(link):
    link.proc.send_signal(signal.SIGKILL)
    link.proc.wait()
    with pytest.raises(SimError, match="ended"):
        link.step()
