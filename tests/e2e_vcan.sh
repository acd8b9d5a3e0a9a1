#!/bin/sh
# End-to-end run on a real vcan0: plant and tcu as two processes, the python-can
# driver selecting D and holding 25 % throttle, candump recording every frame. The
# driver's DRV_Inputs are protected by the third-party autosar-e2e package
# (dct-drive --e2e autosar-e2e), so the TCU's receiver meets someone else's sender.
# Run it where vcan0 is up (tools/with-vcan0 makes sure of that):
#   tools/with-vcan0 -- tests/e2e_vcan.sh OUT_DIR
# It writes OUT_DIR/bus.log (candump -L format) and the processes' logs; the checks
# on the log (tests/test_e2e_vcan.py, dct-check-upshift) run afterwards on the host.
#
# Scheduling: the VM's CPUs are emulated and several times slower than the host's,
# and a Python start (cantools parsing the DBC) takes seconds of CPU there. So the
# driver starts first (in P) and the nodes only once it is sending, and every
# process runs SCHED_FIFO at one priority, above everything else in the VM. (With
# the nodes above the driver, the driver's frames were late more often, and the
# nodes' no more punctual.)
set -eu
out=${1:?usage: e2e_vcan.sh OUT_DIR}
repo=$(cd "$(dirname "$0")/.." && pwd)
bin=${DCT_BIN:-$repo/target/release}
py=${DCT_PYTHON_BIN:-$repo/.venv/bin}
mkdir -p "$out"
ip link show vcan0 >/dev/null
. "$repo/tests/vcan-common.sh" # rt: SCHED_FIFO when allowed

# The log goes to the VM's memory first: writes to the shared host folder cost the
# emulated CPU far more, and are copied once at the end.
live=$(mktemp -p /dev/shm bus.XXXXXX 2>/dev/null || mktemp)
# So do the nodes' logs and events files: a node writes an event as it happens, in its
# cycle, and a write to the share once held the TCU's next cycle back by 2 ms (an
# emulated CPU's cost, not a node's; tools/bench-periods).
nodes_out=$(mktemp -d -p /dev/shm nodes.XXXXXX 2>/dev/null || mktemp -d)
save_nodes() { [ -d "$nodes_out" ] && cp "$nodes_out"/* "$out/" 2>/dev/null; rm -rf "$nodes_out"; }
# The stall probe (tests/vcan-common.sh), the only evidence on which the test may run again.
start_probe "$out/e2e"
trap 'stop_probe; save_nodes' EXIT # an early exit must not leave a SCHED_FIFO 90 process behind
rt 60 candump -r 4194304 -L vcan0 > "$live" &
dump=$!
# Test-only, off unless DCT_E2E_REFERENCE=1 (tools/bench-periods): a 10 ms frame the kernel's
# broadcast manager sends on the same bus, the yardstick for the nodes' periods.
if [ "${DCT_E2E_REFERENCE:-0}" = 1 ]; then
    "$py/python" -m dct_tools.reference --channel vcan0 > "$out/reference.log" 2>&1 &
    reference=$!
fi
# P for 3 s (while the nodes start), then D, then 25 % throttle 0.5 s later, for
# DCT_E2E_DRIVE_S s (default 15; tools/host-clock-figures drives longer).
rt 60 "$py/dct-drive" --interface socketcan --channel vcan0 --e2e autosar-e2e --selector D --throttle 25 \
    --selector-delay 3 --throttle-delay 0.5 --duration "${DCT_E2E_DRIVE_S:-15}" > "$out/drive.log" 2>&1 &
drive=$!
wait_for_driver e2e "$live" "$out/drive.log" || exit 1
RUST_LOG=${RUST_LOG:-info} rt "${DCT_E2E_NODE_PRIO:-60}" "$bin/plant" --iface vcan0 --events "$nodes_out/plant.events" 2> "$nodes_out/plant.log" &
plant=$!
RUST_LOG=${RUST_LOG:-info} rt "${DCT_E2E_NODE_PRIO:-60}" "$bin/tcu" --iface vcan0 --events "$nodes_out/tcu.events" 2> "$nodes_out/tcu.log" &
tcu=$!
test_stall_vm 2> "$out/test-stall.log" & # test-only, off unless DCT_TEST_STALL_VM is set
# Each node's CPU use, from 1 s after its start (start-up left out) to the drive's end; the
# sample (a few short processes) falls in the first 2 s that the period checks leave out:
# taken later, it held the nodes' frames back by up to 2.6 ms in the VM.
(sleep 1; cpu_sample plant="$plant" tcu="$tcu" candump="$dump" > "$out/cpu.start") &
status=0
wait "$drive" || status=$?
cpu_sample plant="$plant" tcu="$tcu" candump="$dump" > "$out/cpu.end"
sleep 0.3
kill -TERM "$tcu" "$plant" 2>/dev/null || true
wait "$tcu" || status=$?
wait "$plant" || status=$?
kill -INT "$dump" 2>/dev/null || true
wait "$dump" 2>/dev/null || true
cp "$live" "$out/bus.log" && rm -f "$live"
stop_probe
save_nodes
if [ -n "${reference:-}" ]; then kill -TERM "$reference" 2>/dev/null || true; wait "$reference" || status=$?; fi

# A down interface: a one-line error that names it and says how to bring it up.
ip link add dev vcan9 type vcan
if "$bin/tcu" --iface vcan9 2> "$out/down.err"; then
    echo "e2e: tcu started on a down interface" >&2; status=1
elif ! grep -q "'vcan9' is down" "$out/down.err" || [ "$(wc -l < "$out/down.err")" -ne 1 ]; then
    echo "e2e: unexpected error for a down interface: $(cat "$out/down.err")" >&2; status=1
fi
ip link del dev vcan9
echo "e2e: $(wc -l < "$out/bus.log") frames recorded; driver: $(tail -n 1 "$out/drive.log")"
exit "$status"
