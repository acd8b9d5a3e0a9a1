#!/bin/sh
# Lockstep time on a real vcan0: `plant` and `tcu` started with --clock lockstep,
# dct-replay --clock lockstep as their clock. Per scenario given (default: the paper's
# 1 -> 2 upshift) it runs `runs` times (default 1) with fresh nodes each time and
# writes OUT/<name>.<k>.log (virtual timestamps), OUT/<name>.<k>.out (summary, speed),
# OUT/<name>.<k>.cpu (the nodes' CPU time, tests/vcan-common.sh's cpu_sample).
# Run it where vcan0 is up (tools/with-vcan0 makes sure of that):
#   tools/with-vcan0 -- tests/lockstep_vcan.sh OUT [RUNS] [SCENARIO...] [--one-process SCENARIO...]
# The scenarios after --one-process run the same way (fresh nodes per run, the same
# OUT/<name>.<k>.log) from one Python process (python -m dct_tools.lockstep_many): in
# the VM a Python start costs seconds, more than a short timeline's run. Their
# expectations are not checked and they write no .out summary.
# DCT_LOCKSTEP_BATCH=STEPS: dct-replay's --batch (default: its own).
# Exit status 1 when any run's expectations failed (or a --one-process run failed).
set -u
out=${1:?usage: lockstep_vcan.sh OUT [RUNS] [SCENARIO...]}
shift
runs=1
case "${1:-}" in [0-9]*) runs=$1; shift ;; esac
repo=$(cd "$(dirname "$0")/.." && pwd)
bin=${DCT_BIN:-$repo/target/release}
py=${DCT_PYTHON_BIN:-$repo/.venv/bin}
[ $# -gt 0 ] || set -- "$repo/tools/scenarios/paper_upshift.yaml"
mkdir -p "$out"
ip link show vcan0 >/dev/null || exit 2
. "$repo/tests/vcan-common.sh" # stop_nodes
status=0
while [ $# -gt 0 ]; do
    sc=$1
    shift
    if [ "$sc" = --one-process ]; then
        echo "lockstep: one process: $# scenarios x $runs runs"
        "$py/python" -m dct_tools.lockstep_many "$out" "$runs" "$@" || status=1
        echo "lockstep: one process: done"
        break
    fi
    name=$(basename "$sc" .yaml)
    k=1
    while [ "$k" -le "$runs" ]; do
        RUST_LOG=${RUST_LOG:-info} "$bin/plant" --iface vcan0 --clock lockstep 2> "$out/$name.$k.plant.log" &
        plant=$!
        RUST_LOG=${RUST_LOG:-info} "$bin/tcu" --iface vcan0 --clock lockstep 2> "$out/$name.$k.tcu.log" &
        tcu=$!
        # both nodes must be listening before the first step (they wait for it)
        i=0
        until grep -q "lockstep time" "$out/$name.$k.plant.log" 2>/dev/null && grep -q "lockstep time" "$out/$name.$k.tcu.log" 2>/dev/null; do
            i=$((i + 1)); [ $i -gt 300 ] && { echo "lockstep: nodes did not start" >&2; exit 1; }
            sleep 0.1
        done
        live=$(mktemp -p /dev/shm "$name.XXXXXX" 2>/dev/null || mktemp)
        rc=0
        "$py/dct-replay" "$sc" --interface socketcan --channel vcan0 --clock lockstep ${DCT_LOCKSTEP_BATCH:+--batch "$DCT_LOCKSTEP_BATCH"} --log "$live" \
            > "$out/$name.$k.out" 2> "$out/$name.$k.err" || rc=$?
        # CPU the nodes used, their start included (tools/bench-lockstep prints it)
        cpu_sample plant=$plant tcu=$tcu > "$out/$name.$k.cpu"
        stop_nodes
        cp "$live" "$out/$name.$k.log" && rm -f "$live"
        echo "lockstep: $name run $k: exit $rc; $(grep -h 'expectations passed\|x real time' "$out/$name.$k.out" | tr '\n' ' ')$(tail -n 1 "$out/$name.$k.err")"
        [ "$rc" -eq 0 ] || status=1
        k=$((k + 1))
    done
done
exit "$status"
