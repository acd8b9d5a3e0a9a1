#!/bin/sh
# canplayer round trip on a real vcan0 (issue 5): a scenario is replayed in real time
# with dct-replay against fresh plant and tcu (OUT/original.log); then only its
# DRV_Inputs frames are played back with canplayer into another fresh plant and tcu
# while candump records the bus (OUT/replayed.log). The checks (same gear sequence)
# run on the host: tests/test_canplayer_vcan.py.
#   tools/with-vcan0 -- tests/canplayer_vcan.sh OUT [SCENARIO]
set -eu
out=${1:?usage: canplayer_vcan.sh OUT [SCENARIO]}
repo=$(cd "$(dirname "$0")/.." && pwd)
sc=${2:-$repo/tools/scenarios/kickdown.yaml}
bin=${DCT_BIN:-$repo/target/release}
py=${DCT_PYTHON_BIN:-$repo/.venv/bin}
mkdir -p "$out"
ip link show vcan0 >/dev/null
. "$repo/tests/vcan-common.sh"

# 1. the original run
start_nodes "$out/original"
live=$(mktemp -p /dev/shm orig.XXXXXX 2>/dev/null || mktemp)
(rt 60 "$py/dct-replay" "$sc" --interface socketcan --channel vcan0 --wait-tcu 60 --log "$live") \
    > "$out/original.out" 2>&1 || true
stop_nodes
cp "$live" "$out/original.log" && rm -f "$live"

# 2. its DRV_Inputs frames only, through canplayer (same timing as recorded)
drv_id=$(dbc_id DRV_Inputs)
grep " $drv_id#" "$out/original.log" > "$out/drv_only.log"
start_nodes "$out/replayed"
sleep 2 # let both nodes start before the driver's first frame (as --wait-tcu did)
live=$(mktemp -p /dev/shm repl.XXXXXX 2>/dev/null || mktemp)
rt 60 candump -L vcan0 > "$live" &
dump=$!
sleep 0.5
(rt 60 canplayer -I "$out/drv_only.log") # in a subshell: rt execs
sleep 0.3
kill -INT "$dump" 2>/dev/null || true
wait "$dump" 2>/dev/null || true
stop_nodes
cp "$live" "$out/replayed.log" && rm -f "$live"
echo "canplayer: $(wc -l < "$out/drv_only.log") DRV_Inputs frames played, $(wc -l < "$out/replayed.log") frames recorded"
