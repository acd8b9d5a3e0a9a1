# Sourced by the scripts that run nodes on vcan0 (tests/*_vcan.sh, tools/scenarios/run-on-vcan.sh).
# They set $bin (the directory of the plant and tcu binaries) before calling start_nodes.
#
# rt PRIO CMD...: runs CMD SCHED_FIFO at PRIO when allowed (root in the VM), else as is.
# It execs: started as `rt PRIO CMD &` it runs in a subshell that exec replaces, so $!
# is the command itself and kill reaches it; in the foreground, wrap it in ( ).
rt() { prio=$1; shift; if chrt -f "$prio" true 2>/dev/null; then exec chrt -f "$prio" "$@"; else exec "$@"; fi; }

# dbc_id NAME: the message's frame ID as candump writes it (3 or 8 hex digits), from the
# DBC (no ID is written by hand: tests/test_no_hand_written_ids.py); needs $py.
dbc_id() { "$py/python" -m dct_tools.dbcid "$1"; }

# wait_for_driver NAME LIVE_LOG DRIVER_LOG: waits until the candump log LIVE_LOG holds a
# DRV_Inputs frame; after 600 tries (about 60 s) says so and shows DRIVER_LOG.
wait_for_driver() {
    drv_id=$(dbc_id DRV_Inputs) || return 1
    i=0
    until grep -q " $drv_id#" "$2" 2>/dev/null; do
        i=$((i + 1))
        if [ $i -gt 600 ]; then echo "$1: the driver sent nothing in 60 s" >&2; cat "$3" >&2; return 1; fi
        sleep 0.1
    done
}

# start_probe PREFIX: starts the stall probe (tools/stall-probe: no part of the product),
# SCHED_FIFO 90, above every process of a run, writing PREFIX.probe; its pid in $probe.
# The tests retry a run only when its probe saw the machine stall (issue 14).
# The records go to the VM's memory first (as the bus logs do: a write to the 9p share
# would cost the probe's own writer thread at that priority), and are copied at the stop.
# DCT_PROBE_LATE_MS (default 5, the retry rule's) records smaller delays too
# (tools/bench-periods sets 1: the machine's own hiccups beside a late frame).
start_probe() {
    probe= probe_dest=$1.probe
    if [ ! -x "$bin/stall-probe" ]; then
        echo "error no $bin/stall-probe (cargo build --release)" > "$probe_dest"
        return 0
    fi
    probe_live=$(mktemp -p /dev/shm probe.XXXXXX 2>/dev/null || mktemp)
    rt 90 "$bin/stall-probe" --out "$probe_live" --late-ms "${DCT_PROBE_LATE_MS:-5}" &
    probe=$!
}

# stop_probe: SIGTERM to $probe (its records are written as they happen), waits, and
# copies them to PREFIX.probe.
stop_probe() {
    [ -n "${probe:-}" ] || return 0
    kill -TERM "$probe" 2>/dev/null || true
    wait "$probe" 2>/dev/null || true
    cp "$probe_live" "$probe_dest" && rm -f "$probe_live"
    probe=
}

# start_nodes PREFIX: starts the stall probe (start_probe), then plant and tcu on vcan0,
# SCHED_FIFO 60 (see rt), logging to PREFIX.plant.log and PREFIX.tcu.log; their pids in
# $plant and $tcu.
start_nodes() {
    start_probe "$1"
    RUST_LOG=${RUST_LOG:-info} rt 60 "$bin/plant" --iface vcan0 2> "$1.plant.log" &
    plant=$!
    RUST_LOG=${RUST_LOG:-info} rt 60 "$bin/tcu" --iface vcan0 2> "$1.tcu.log" &
    tcu=$!
}

# stop_nodes: SIGTERM to $tcu and $plant, and waits for both, whatever their status;
# then stops the probe.
stop_nodes() {
    kill -TERM "$tcu" "$plant" 2>/dev/null || true
    wait "$tcu" 2>/dev/null || true
    wait "$plant" 2>/dev/null || true
    stop_probe
}

# test_stall_vm: a test-only stall of the whole VM, for the retry rule's demonstration
# (issue 14). Off unless DCT_TEST_STALL_VM=FILE is set: each call adds one to the count in
# FILE, and the first (count 1) stops every CPU for 200 ms, 6 s after the call: a busy loop
# per CPU at SCHED_FIFO 98, above the probe (90) and the nodes (60), ended by `timeout` at 99.
# To the guest that is what the emulator pausing looks like; run it in the background.
test_stall_vm() {
    [ -n "${DCT_TEST_STALL_VM:-}" ] || return 0
    n=$(( $(cat "$DCT_TEST_STALL_VM" 2>/dev/null || echo 0) + 1 ))
    echo "$n" > "$DCT_TEST_STALL_VM"
    [ "$n" = 1 ] || return 0
    echo "test_stall_vm: DCT_TEST_STALL_VM is set (test only): every CPU stops for 200 ms in 6 s" >&2
    sleep 6
    for c in $(seq 0 $(( $(nproc) - 1 ))); do
        taskset -c "$c" chrt -f 99 timeout 0.2 chrt -f 98 sh -c 'while :; do :; done' &
    done
    wait
}

# cpu_sample NAME=PID...: one line per process, "NAME CPU_S UPTIME_S MAJFLT": the CPU time
# it has used (user + system, /proc/PID/stat), the machine's uptime (/proc/uptime) when read
# and its major page faults so far (each one a read from disk that stops the process).
# Two samples give a node's CPU use over the window between them, in per cent of one core
# (tools/bench-periods, issue 15); a process that is gone gives no line. A subshell: its
# variables (name, pid, ...) would overwrite the caller's, sh having no local ones.
cpu_sample() (
    tck=$(getconf CLK_TCK)
    up=$(cut -d' ' -f1 /proc/uptime)
    for np in "$@"; do
        name=${np%%=*} pid=${np#*=}
        # The fields after the command's name, which may hold spaces: ") S PPID ...".
        stat=$(sed 's/^.*) //' "/proc/$pid/stat" 2>/dev/null) || continue
        echo "$stat" | awk -v n="$name" -v t="$tck" -v u="$up" '{ printf "%s %.3f %s %d\n", n, ($12 + $13) / t, u, $10 }'
    done
)
