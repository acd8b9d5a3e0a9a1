"""The README's diagnostics tables are generated from uds/diagnostics.toml
(dct_tools.diagnostics.readme_tables); this fails when they disagree.
DCT_UPDATE_README=1 rewrites the block instead."""

from __future__ import annotations

import os
from pathlib import Path

from dct_tools import diagnostics

README = Path(__file__).resolve().parents[1] / "README.md"
BEGIN = "<!-- diagnostics tables: generated from uds/diagnostics.toml by dct_tools.diagnostics -->"
END = "<!-- end of diagnostics tables -->"


def test_the_readme_tables_are_the_description():
    text = README.read_text()
    assert BEGIN in text and END in text, "README: no diagnostics tables block"
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    fresh = f"{BEGIN}\n{diagnostics.readme_tables(diagnostics.load())}\n{END}"
    if os.environ.get("DCT_UPDATE_README") == "1":
        README.write_text(head + fresh + tail)
    assert head + fresh + tail == text, "README diagnostics tables differ from uds/diagnostics.toml"


def test_the_readme_udsoncan_example_reads_the_vin(tmp_path):
    """The README's udsoncan block, as it stands, against a running `tcu` on
    udp_multicast in a private network namespace."""
    import re
    import subprocess
    import sys

    import netns

    bin_dir = Path(os.environ.get("DCT_UDP_BIN_DIR", README.parent / "target" / "release"))
    netns.require("README udsoncan example", bin_dir)
    block = re.search(r"<!-- udsoncan example -->\n```python\n(.*?)```", README.read_text(), re.S)
    assert block, "README: no udsoncan example"
    script = tmp_path / "example.py"
    script.write_text(block.group(1))
    shell = (f"{bin_dir / 'tcu'} --iface udp_multicast:239.74.163.2 2>{tmp_path / 'tcu.log'} & t=$!; "
             f"sleep 0.5; {sys.executable} {script}; rc=$?; kill $t; wait $t; exit $rc")
    p = subprocess.run(netns.in_private_netns("sh", "-c", shell), capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr[-2000:]
    vin = p.stdout.strip()
    assert len(vin) == 17 and vin.isalnum() and not set("IOQ") & set(vin), vin
