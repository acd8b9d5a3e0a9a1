"""dct_tools.reference's checks before it opens a bus: a reference frame must never be taken
for a message of the matrix, and its ID and period must make sense (the sending itself needs
the kernel's broadcast manager: tools/bench-periods runs it on the VM's vcan0)."""
from __future__ import annotations

import pytest

from dct_tools import load_db
from dct_tools import reference


CLUTCH_CMD = load_db().get_message_by_name("TCU_ClutchCmd").frame_id


@pytest.mark.parametrize("args, says", [
    (["--id", hex(CLUTCH_CMD)], "is the DBC's TCU_ClutchCmd"),
    (["--id", "0x800"], "not a standard 11-bit ID"),
    (["--period-ms", "0"], "--period-ms must be positive"),
])
def test_bad_arguments_are_refused_with_the_reason(args, says, capsys):
    with pytest.raises(SystemExit) as e:
        reference.main(["--channel", "nosuchcan0"] + args)
    assert e.value.code == 2
    assert says in capsys.readouterr().err


def test_the_default_id_is_no_message_of_the_matrix():
    assert reference.DEFAULT_ID not in {m.frame_id for m in load_db().messages}


def test_a_missing_interface_is_a_one_line_error(capsys):
    assert reference.main(["--channel", "nosuchcan0", "--duration", "0.1"]) == 1
    assert "cannot open nosuchcan0" in capsys.readouterr().err
