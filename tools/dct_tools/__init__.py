"""Host-side tools for the DCT TCU emulator.

Everything here takes frame layouts from the single CAN matrix
``dbc/dct.dbc`` (via cantools) so the Python side can never drift from the
Rust side, which generates its types from the same file.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["dbc_path", "load_db", "load_db_or_exit"]

#: Environment variable that overrides the DBC location (for out-of-tree use).
DBC_ENV = "DCT_DBC"


#: python-can's IPv4 udp_multicast group, every tool's channel for that interface unless told.
UDP_MULTICAST_GROUP = "239.74.163.2"


def default_channel(interface: str) -> str:
    """The channel a tool opens when given none: python-can's IPv4 group for
    udp_multicast, vcan0 for anything else."""
    return UDP_MULTICAST_GROUP if interface == "udp_multicast" else "vcan0"


def dbc_path(override: str | os.PathLike[str] | None = None) -> Path:
    """Return the DBC to use: ``override``, else ``$DCT_DBC``, else ``<repo>/dbc/dct.dbc``.

    The default is resolved relative to this package (``tools/dct_tools`` ->
    ``<repo>``) so an editable install finds the repo's matrix from any cwd.
    """
    if override:
        return Path(override)
    env = os.environ.get(DBC_ENV)
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / "dbc" / "dct.dbc"


def load_db(override: str | os.PathLike[str] | None = None):  # -> cantools.database.Database
    """Load the CAN matrix strictly (overlapping signals etc. are errors, not warnings)."""
    import cantools  # local import: keeps `import dct_tools` cheap

    return cantools.database.load_file(str(dbc_path(override)), database_format="dbc", strict=True)


def load_db_or_exit(override: str | os.PathLike[str] | None, prog: str):
    """load_db for console scripts: a one-line error and exit status 2 instead of a traceback."""
    import sys

    import cantools

    try:
        return load_db(override)
    except (OSError, ValueError, cantools.errors.Error) as exc:
        print(f"{prog}: cannot load DBC {dbc_path(override)}: {exc}", file=sys.stderr)
        raise SystemExit(2) from None


def die_with_parent() -> None:
    """A ``preexec_fn`` for a node started with subprocess: in the child before exec, it
    asks Linux for SIGTERM when the starting thread's process dies (PR_SET_PDEATHSIG),
    so a starter killed with SIGKILL (a test's timeout, a killed pytest) leaves no node
    running, or waiting for a lockstep step forever."""
    import ctypes
    import signal

    PR_SET_PDEATHSIG = 1
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
