#!/bin/sh
# Two hosts on real SocketCAN (issue 16), inside the VM: network namespaces A and B,
# each holding one end of a vxcan pair (vxa0 in A, vxb0 in B) while the peers (vxa1,
# vxb1) stay in the VM's own namespace, joined by the kernel's CAN gateway (can-gw:
# `cangw` routes every frame from vxa1 to vxb1 and back). "Host A" runs the plant on
# vxa0; "host B" runs the TCU, the python-can driver and candump on vxb0. A frame gets
# from one host to the other only through vxcan and can-gw.
#   tools/with-vcan0 --module vxcan -- tests/two_hosts_vcan.sh OUT_DIR
# It writes OUT_DIR/bus_b.log (candump -L on host B), the gateway's counters
# (cangw.txt) and the processes' logs; tests/test_two_hosts_vcan.py checks them.
set -eu
out=${1:?usage: two_hosts_vcan.sh OUT_DIR}
repo=$(cd "$(dirname "$0")/.." && pwd)
bin=${DCT_BIN:-$repo/target/release}
py=${DCT_PYTHON_BIN:-$repo/.venv/bin}
mkdir -p "$out"
. "$repo/tests/vcan-common.sh" # rt: SCHED_FIFO when allowed

# Unique names: the VM sees the host's /run (its files are shared), so /run/netns is too.
A=dct-a-$$ B=dct-b-$$
ip netns add "$A"
ip netns add "$B"
cleanup() { ip netns del "$A" 2>/dev/null || true; ip netns del "$B" 2>/dev/null || true; }
trap cleanup EXIT
ip link add vxa0 netns "$A" type vxcan peer name vxa1
ip link add vxb0 netns "$B" type vxcan peer name vxb1
ip link set vxa1 up
ip link set vxb1 up
ip -n "$A" link set vxa0 up
ip -n "$B" link set vxb0 up
cangw -A -s vxa1 -d vxb1 -e
cangw -A -s vxb1 -d vxa1 -e
ip -n "$A" -o link > "$out/links_a.txt"
ip -n "$B" -o link > "$out/links_b.txt"

# In the VM's memory first (as tests/e2e_vcan.sh does: the shared folder is slow).
live=$(mktemp -p /dev/shm bus.XXXXXX 2>/dev/null || mktemp)
rt 60 ip netns exec "$B" candump -r 4194304 -L vxb0 > "$live" &
dump=$!
rt 60 ip netns exec "$B" "$py/dct-drive" --interface socketcan --channel vxb0 --selector D --throttle 25 \
    --selector-delay 3 --throttle-delay 0.5 --duration 15 > "$out/drive.log" 2>&1 &
drive=$!
wait_for_driver two_hosts "$live" "$out/drive.log" || exit 1
RUST_LOG=${RUST_LOG:-info} rt 60 ip netns exec "$A" "$bin/plant" --iface vxa0 2> "$out/plant.log" &
plant=$!
RUST_LOG=${RUST_LOG:-info} rt 60 ip netns exec "$B" "$bin/tcu" --iface vxb0 2> "$out/tcu.log" &
tcu=$!
status=0
wait "$drive" || status=$?
sleep 0.3
kill -TERM "$tcu" "$plant" 2>/dev/null || true
wait "$tcu" || status=$?
wait "$plant" || status=$?
kill -INT "$dump" 2>/dev/null || true
wait "$dump" 2>/dev/null || true
cangw -L > "$out/cangw.txt" || true # (cangw -L exits non-zero after listing)
cp "$live" "$out/bus_b.log" && rm -f "$live"
echo "two_hosts: $(wc -l < "$out/bus_b.log") frames recorded on host B; driver: $(tail -n 1 "$out/drive.log")"
exit "$status"
