"""Reference encoding vectors made with cantools, in the format of the Rust ``dbc-vectors`` bin.

Why: tests/test_dbc_crosscheck.py compares the Rust codec with cantools from
JSON lines.  This module produces the same format from cantools alone, so the
comparison logic can be tested (and a Rust implementer can diff against it):

    python -m dct_tools.vectors [--dbc PATH] [-o OUT]

One line per (message, kind) with kind in min, max, zero, mid: every signal of
the message is set to that point of its DBC [min|max] range; E2E-protected
messages get the alive counter of that kind and the computed checksum.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any, Iterator, Sequence

from . import dbc_path, e2e, load_db_or_exit

KINDS = ("min", "max", "zero", "mid")


def raw_limits(sig: Any) -> tuple[int, int]:
    """Raw values of the signal's DBC minimum and maximum (bit range if those are unset)."""
    lo_bits = -(1 << (sig.length - 1)) if sig.is_signed else 0
    hi_bits = (1 << (sig.length - 1)) - 1 if sig.is_signed else (1 << sig.length) - 1
    conv = sig.conversion
    lo = lo_bits if sig.minimum is None else int(conv.numeric_scaled_to_raw(sig.minimum))
    hi = hi_bits if sig.maximum is None else int(conv.numeric_scaled_to_raw(sig.maximum))
    return min(lo, hi), max(lo, hi)


def raw_for(sig: Any, kind: str) -> int:
    lo, hi = raw_limits(sig)
    if kind == "min":
        return lo
    if kind == "max":
        return hi
    if kind == "zero":
        zero = int(sig.conversion.numeric_scaled_to_raw(0))
        return min(max(zero, lo), hi)
    return (lo + hi) // 2


def vectors(db: Any) -> Iterator[dict[str, Any]]:
    for msg in db.messages:
        for kind in KINDS:
            raw = {s.name: raw_for(s, kind) for s in msg.signals}
            if e2e.is_protected(msg):
                ctr = f"{msg.name}_AliveCounter"
                raw[ctr] = min(raw[ctr], e2e.COUNTER_MAX)
                phys = msg.decode(msg.encode(raw, scaling=False), decode_choices=False, scaling=True)
                data = e2e.encode_protected(db, msg.name, phys, raw[ctr])
            else:
                data = msg.encode(raw, scaling=False, strict=True)
            yield {
                "message": msg.name,
                "kind": kind,
                "raw": msg.decode(data, decode_choices=False, scaling=False),
                "physical": msg.decode(data, decode_choices=False, scaling=True),
                "data": data.hex(),
            }


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m dct_tools.vectors", description="Print cantools reference vectors as JSON lines.")
    p.add_argument("--dbc", default=None, help=f"CAN matrix (default: $DCT_DBC, else {dbc_path(None)})")
    p.add_argument("-o", "--output", default="-", help="output file (default: stdout)")
    args = p.parse_args(argv)
    db = load_db_or_exit(args.dbc, "dct_tools.vectors")
    out = sys.stdout if args.output == "-" else open(args.output, "w", encoding="utf-8")
    try:
        for v in vectors(db):
            out.write(json.dumps(v) + "\n")
    finally:
        if out is not sys.stdout:
            out.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
