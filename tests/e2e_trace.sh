#!/bin/sh
# tests/e2e_vcan.sh under the kernel's scheduler trace (ftrace: every context switch,
# wake-up, interrupt and softirq on every CPU), to see what ran when a node's frame was
# late: how khugepaged was found holding a vCPU for 2 ms (tools/vm/run). In the VM, root:
#   DCT_E2E_REFERENCE=1 tools/with-vcan0 -- tests/e2e_trace.sh OUT_DIR
# Writes OUT_DIR's files as tests/e2e_vcan.sh does, plus trace.txt (the trace, times on
# CLOCK_MONOTONIC, with a line "tracing_mark_write: wall S" at its start and end that
# gives the wall clock, candump's timestamps, at that instant) and trace-stats.txt (per
# CPU; "overrun: 0" means nothing was lost). Not part of CI: the trace costs the VM time.
set -eu
out=${1:?usage: e2e_trace.sh OUT_DIR}
repo=$(cd "$(dirname "$0")/.." && pwd)
t=/sys/kernel/tracing
[ -d "$t/events" ] || mount -t tracefs nodev "$t" || { echo "e2e_trace.sh: no tracefs at $t" >&2; exit 2; }
echo 0 > "$t/tracing_on"
echo 30000 > "$t/buffer_size_kb" # per CPU: a 15 s drive takes about 12 MB
echo > "$t/trace"
echo mono > "$t/trace_clock"
for e in sched/sched_switch sched/sched_wakeup irq/softirq_entry irq/softirq_exit irq/irq_handler_entry; do
    echo 1 > "$t/events/$e/enable"
done
stop() {
    echo "wall $(date +%s.%N)" > "$t/trace_marker"
    echo 0 > "$t/tracing_on"
    mkdir -p "$out"
    cat "$t/trace" > "$out/trace.txt"
    cat "$t"/per_cpu/cpu*/stats > "$out/trace-stats.txt"
    echo > "$t/trace"
}
trap stop EXIT
echo 1 > "$t/tracing_on"
echo "wall $(date +%s.%N)" > "$t/trace_marker"
"$repo/tests/e2e_vcan.sh" "$out"
