"""python -m dct_tools.dbcid: the shell scripts' frame IDs, from the DBC."""

from __future__ import annotations

from dct_tools import candump, dbcid, load_db


def test_every_message_in_candump_form_parses_back(capsys):
    db = load_db()
    assert dbcid.main([m.name for m in db.messages]) == 0
    ids = capsys.readouterr().out.split()
    assert len(ids) == len(db.messages)
    for m, text in zip(db.messages, ids):
        # the form candump -l writes, so a grep for " ID#" finds the message's frames
        f = candump.parse_line(f"(1.000000) vcan0 {text}#00")
        assert (f.arbitration_id, f.is_extended) == (m.frame_id, m.is_extended_frame)
        assert len(text) == (8 if m.is_extended_frame else 3) and text == text.upper()


def test_formats_and_unknown_name(capsys):
    db = load_db()
    st = db.get_message_by_name("TCU_Status")
    assert dbcid.main(["--format", "hex", "TCU_Status"]) == 0
    assert dbcid.main(["--format", "dec", "TCU_Status"]) == 0
    assert capsys.readouterr().out.split() == [f"0x{st.frame_id:X}", str(st.frame_id)]
    assert dbcid.main(["NoSuchMessage"]) == 2
    assert "no message 'NoSuchMessage'" in capsys.readouterr().err
