"""Frame IDs from the DBC for shell scripts, so none is written by hand there either.

    python -m dct_tools.dbcid DRV_Inputs              the ID as candump writes it (3 or 8 hex digits)
    python -m dct_tools.dbcid --format hex TCU_Status hex with 0x
    python -m dct_tools.dbcid --format dec TCU_Status decimal

One line per message name given; exit status 2 for a name the DBC does not have.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any, Sequence

from . import dbc_path, load_db_or_exit


def candump_id(msg: Any) -> str:
    """The ID as candump -l writes it: 3 hex digits, 8 for an extended frame, upper case."""
    return f"{msg.frame_id:08X}" if msg.is_extended_frame else f"{msg.frame_id:03X}"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m dct_tools.dbcid", description="Print frame IDs of DBC messages.")
    p.add_argument("names", nargs="+", metavar="MESSAGE")
    p.add_argument("--format", choices=("candump", "hex", "dec"), default="candump")
    p.add_argument("--dbc", default=None, help=f"CAN matrix (default: $DCT_DBC, else {dbc_path(None)})")
    args = p.parse_args(argv)
    db = load_db_or_exit(args.dbc, "dct_tools.dbcid")
    for name in args.names:
        try:
            msg = db.get_message_by_name(name)
        except KeyError:
            print(f"dct_tools.dbcid: no message {name!r} in {dbc_path(args.dbc)}", file=sys.stderr)
            return 2
        print({"candump": candump_id(msg), "hex": f"0x{msg.frame_id:X}", "dec": str(msg.frame_id)}[args.format])
    return 0


if __name__ == "__main__":
    sys.exit(main())
