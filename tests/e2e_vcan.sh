#!/bin/sh
# End-to-end run on a real vcan0: plant and tcu as two processes, the python-can
# driver selecting D and holding 25 % throttle, candump recording every frame.
# Run it where vcan0 is up (tools/with-vcan0 makes sure of that):
#   tools/with-vcan0 -- tests/e2e_vcan.sh OUT_DIR
# It writes OUT_DIR/bus.log (candump -L format) and the processes' logs; the checks
# on the log (tests/test_e2e_vcan.py, dct-check-upshift) run afterwards on the host.
set -eu
out=${1:?usage: e2e_vcan.sh OUT_DIR}
repo=$(cd "$(dirname "$0")/.." && pwd)
bin=${DCT_BIN:-$repo/target/release}
py=${DCT_PYTHON_BIN:-$repo/.venv/bin}
duration=${DCT_E2E_DURATION:-11}
mkdir -p "$out"
ip link show vcan0 >/dev/null

candump -L vcan0 > "$out/bus.log" &
dump=$!
RUST_LOG=${RUST_LOG:-info} "$bin/plant" --iface vcan0 2> "$out/plant.log" &
plant=$!
RUST_LOG=${RUST_LOG:-info} "$bin/tcu" --iface vcan0 2> "$out/tcu.log" &
tcu=$!
sleep 1
status=0
"$py/dct-drive" --interface socketcan --channel vcan0 --selector D --throttle 25 \
    --duration "$duration" > "$out/drive.log" 2>&1 || status=$?
sleep 0.3
kill -TERM "$tcu" "$plant" 2>/dev/null || true
wait "$tcu" || status=$?
wait "$plant" || status=$?
kill -INT "$dump" 2>/dev/null || true
wait "$dump" 2>/dev/null || true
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
