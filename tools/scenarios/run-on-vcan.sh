#!/bin/sh
# Replay scenarios on a real vcan0 against fresh plant and tcu processes.
# Run it where vcan0 is up, e.g. in the VM:
#   tools/with-vcan0 -- tools/scenarios/run-on-vcan.sh OUT [SENDER] [SCENARIO...]
# SENDER is dct-replay's --sender (auto, deadline or bcm; default auto: bcm); SCENARIO
# defaults to tools/scenarios/paper_upshift.yaml.  Per scenario it writes
# OUT/<name>.log (the candump log, from the scenario's t = 0), OUT/<name>.out
# (dct-replay's summary and report) and the nodes' logs; exit status 1 when any
# scenario's expectations failed.
#
# The nodes start first; dct-replay holds the scenario's start values (P) until
# the TCU reports fault-free status (--wait-tcu), because a Python start takes
# seconds in the emulated VM and the TCU meanwhile flags the driver as lost.
# Every process runs SCHED_FIFO at one priority, as in tests/e2e_vcan.sh.
set -u
out=${1:?usage: run-on-vcan.sh OUT [auto|deadline|bcm] [SCENARIO...]}
shift
sender=auto
if [ $# -gt 0 ] && { [ "$1" = auto ] || [ "$1" = deadline ] || [ "$1" = bcm ]; }; then sender=$1; shift; fi
repo=$(cd "$(dirname "$0")/../.." && pwd)
bin=${DCT_BIN:-$repo/target/release}
py=${DCT_PYTHON_BIN:-$repo/.venv/bin}
[ $# -gt 0 ] || set -- "$repo/tools/scenarios/paper_upshift.yaml"
mkdir -p "$out"
ip link show vcan0 >/dev/null || exit 2
. "$repo/tests/vcan-common.sh"
status=0
for sc in "$@"; do
    name=$(basename "$sc" .yaml)
    start_nodes "$out/$name"
    rc=0
    # The log goes to the VM's memory first (writes to the 9p share are slow), then is copied.
    live=$(mktemp -p /dev/shm "$name.XXXXXX" 2>/dev/null || mktemp)
    # In a subshell: rt execs, and must not replace this script.
    (rt 60 "$py/dct-replay" "$sc" --interface socketcan --channel vcan0 --sender "$sender" --wait-tcu 60 \
        --log "$live" --report) > "$out/$name.out" 2> "$out/$name.err" || rc=$?
    stop_nodes
    cp "$live" "$out/$name.log" 2>/dev/null && rm -f "$live"
    echo "run-on-vcan: $name ($sender): exit $rc; $(grep 'expectations passed' "$out/$name.out" || tail -n 1 "$out/$name.err")"
    [ "$rc" -eq 0 ] || status=1
done
exit "$status"
