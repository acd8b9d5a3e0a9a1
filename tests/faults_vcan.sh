#!/bin/bash
# Fault campaign on a real vcan0: plant and tcu as two processes, the python-can
# driver in D at a steady throttle, candump recording every frame, while this script
#   1. lets the car drive (launch in 1st),
#   2. kill -9 the plant, restarts it 2 s later,
#   3. kill -9 the TCU, restarts it 2 s later,
#   4. takes vcan0 down for 2 s and up again (nobody is restarted),
#   5. floods the bus with cangen -g 0 (random IDs, lengths and data) for DCT_FLOOD_S s,
#   6. has tools/dct_tools/inject.py send DRV_Inputs with a wrong CRC, a repeated
#      counter and a counter jump (50 of each) between the driver's frames,
#   7. then DCT_Status, the plant's gearbox status, with a wrong CRC and a counter jump
#      (50 of each) between the plant's frames, each claiming gears the TCU never
#      commanded (1st on the odd shaft, reverse on the even one).
# Run it where vcan0 is up (tools/with-vcan0 makes sure of that):
#   tools/with-vcan0 -- tests/faults_vcan.sh OUT_DIR
# It writes OUT_DIR/bus.log (candump -L), OUT_DIR/events.txt (one line per action:
# gettimeofday seconds, /proc/uptime seconds, event name and details; the same clock
# as candump's timestamps), the processes' logs and OUT_DIR/alive.txt. The checks run
# afterwards on the host (tests/test_faults_vcan.py).
#
# Scheduling as in e2e_vcan.sh: the driver starts first, every node runs SCHED_FIFO 60;
# cangen runs SCHED_OTHER at nice 19, so the flood takes only the CPU the nodes leave.
# Bash (not sh) for $EPOCHREALTIME: an exec of date costs 70-300 ms in the VM.
set -eu
out=${1:?usage: faults_vcan.sh OUT_DIR}
repo=$(cd "$(dirname "$0")/.." && pwd)
bin=${DCT_BIN:-$repo/target/release}
py=${DCT_PYTHON_BIN:-$repo/.venv/bin}
throttle=${DCT_FAULT_THROTTLE:-25}
# 10 s: ~220,000 random frames. The emulated CPU runs flat out through the flood, so each
# of its guest seconds costs the host many: with 30 s the campaign took 869-885 s on
# 2026-12-22, with 10 s 356 s.
flood_s=${DCT_FLOOD_S:-10}
mkdir -p "$out"
rm -f "$out"/bus.log "$out"/events.txt "$out"/*.log "$out"/alive.txt "$out"/*.events "$out"/*.probe
ip link show vcan0 >/dev/null
. "$repo/tests/vcan-common.sh"

shm=$(mktemp -d -p /dev/shm faults.XXXXXX 2>/dev/null || mktemp -d)
live=$shm/bus.log
evf=$shm/events.txt
go=$shm/inject.go
go_status=$shm/inject_status.go
: >"$evf"
ev() { local t=$EPOCHREALTIME up; read -r up _ </proc/uptime; printf '%s %s %s\n' "$t" "$up" "$*" >>"$evf"; }
now_us() { local t=$EPOCHREALTIME; echo $((10#${t/./})); }
# Sleeps until an absolute gettimeofday instant in microseconds (sleep is an exec here).
sleep_until() {
    local d=$(($1 - $(now_us)))
    [ "$d" -gt 0 ] && sleep "$((d / 1000000)).$(printf '%06d' $((d % 1000000)))"
    return 0
}
alive() { kill -0 "$1" 2>/dev/null && echo 1 || echo 0; }

# Each node appends its events (losses, DTCs, E2E drops, ...) as JSON lines: the test
# reads those, not the log text. In /dev/shm like the bus log: the flood makes E2E drops
# by the thousand, and a write each over the VM's 9p share would slow the nodes.
start_plant() { RUST_LOG=${RUST_LOG:-info} rt 60 "$bin/plant" --iface vcan0 --events "$shm/plant.events" 2>>"$out/plant.log" & plant=$!; ev plant_started pid=$plant; }
start_tcu() { RUST_LOG=${RUST_LOG:-info} rt 60 "$bin/tcu" --iface vcan0 --events "$shm/tcu.events" 2>>"$out/tcu.log" & tcu=$!; ev tcu_started pid=$tcu; }

ev campaign_start
# The stall probe (tests/vcan-common.sh), the only evidence on which the test may run again.
start_probe "$out/faults"
trap stop_probe EXIT # an early exit must not leave a SCHED_FIFO 90 process behind
# -D: candump keeps running while vcan0 is down; -d: reports its own drops in the log.
rt 60 candump -D -d -r 8388608 -L vcan0 >"$live" &
dump=$!
rt 60 "$py/dct-drive" --interface socketcan --channel vcan0 --selector D --throttle "$throttle" \
    --selector-delay 3 --throttle-delay 0.5 --duration 900 >"$out/drive.log" 2>&1 &
drive=$!
ev driver_started pid=$drive
wait_for_driver faults "$live" "$out/drive.log" || exit 1
t_drv=$(now_us)
ev driver_sending
start_plant
start_tcu
# The injector imports python-can now, at SCHED_OTHER (below the FIFO nodes), and waits
# for its trigger file; it switches itself to SCHED_FIFO 50 once triggered: above
# everything else, but below the nodes and the driver, which it must not delay.
"$py/python" -m dct_tools.inject --channel vcan0 --crc 50 --repeat 50 --jump 50 --jump-by 7 \
    --every 4 --gap 0.5 --trigger "$go" --fifo 50 >"$shm/inject.log" 2>"$out/inject.err" &
inj=$!
ev injector_started pid=$inj
"$py/python" -m dct_tools.inject --channel vcan0 --message DCT_Status --crc 50 --repeat 0 --jump 50 --jump-by 7 \
    --forge DCT_OddGearEngaged=Gear1 --forge DCT_EvenGearEngaged=Reverse \
    --every 4 --gap 0.5 --trigger "$go_status" --fifo 50 >"$shm/inject_status.log" 2>"$out/inject_status.err" &
inj_status=$!
ev status_injector_started pid=$inj_status

# 1. steady driving: P 3 s, D, throttle 0.5 s later, then 6 s of driving.
sleep_until $((t_drv + 9500000))
ev steady_end plant=$(alive $plant) tcu=$(alive $tcu)

# 2. plant killed, restarted 2 s later.
ev kill_plant pid=$plant
kill -9 "$plant"
wait "$plant" 2>/dev/null || true
ev plant_dead
sleep 2
ev restart_plant
start_plant
sleep 4

# 3. TCU killed, restarted 2 s later.
ev kill_tcu pid=$tcu
kill -9 "$tcu"
wait "$tcu" 2>/dev/null || true
ev tcu_dead
sleep 2
ev restart_tcu
start_tcu
sleep 4

# 4. vcan0 down for 2 s, then up; nobody is restarted.
ev link_down
ip link set vcan0 down
ev link_down_done
sleep 2
ev link_up
ip link set vcan0 up
ev link_up_done
sleep 4
ev link_check plant=$(alive $plant) tcu=$(alive $tcu) drive=$(alive $drive) candump=$(alive $dump)

# 5. flood: random IDs, lengths and data, as fast as cangen can (ENOBUFS ignored).
ev flood_start
nice -n 19 cangen vcan0 -g 0 -i &
cg=$!
sleep "$flood_s"
kill -TERM "$cg" 2>/dev/null || true
wait "$cg" 2>/dev/null || true
ev flood_end plant=$(alive $plant) tcu=$(alive $tcu)
sleep 3

# 6. injection of bad DRV_Inputs.
ev inject_trigger injector=$(alive $inj)
: >"$go"
status=0
wait "$inj" || { echo "faults: the injector failed ($?): $(tail -n 3 "$out/inject.err")" >&2; status=1; }
ev inject_done

# 7. injection of forged DCT_Status.
ev inject_status_trigger injector=$(alive $inj_status)
: >"$go_status"
wait "$inj_status" || { echo "faults: the status injector failed ($?): $(tail -n 3 "$out/inject_status.err")" >&2; status=1; }
ev inject_status_done
sleep 1.5
ev campaign_end plant=$(alive $plant) tcu=$(alive $tcu) drive=$(alive $drive)
{
    echo "plant $(alive $plant)"
    echo "tcu $(alive $tcu)"
    echo "drive $(alive $drive)"
    echo "candump $(alive $dump)"
} >"$shm/alive.txt"

ps -o pid,comm,time,pcpu -p "$dump,$plant,$tcu,$drive" >"$out/cpu.txt" 2>&1 || true
kill -TERM "$drive" 2>/dev/null || true
wait "$drive" || true # send errors while vcan0 was down make its status 1
sleep 0.3
kill -TERM "$tcu" "$plant" 2>/dev/null || true
wait "$tcu" || { echo "faults: tcu exited $?" >&2; status=1; }
wait "$plant" || { echo "faults: plant exited $?" >&2; status=1; }
kill -INT "$dump" 2>/dev/null || true
wait "$dump" 2>/dev/null || true
cp "$live" "$out/bus.log"
cp "$evf" "$out/events.txt"
cp "$shm/tcu.events" "$shm/plant.events" "$out/"
cp "$shm/inject.log" "$out/inject.log"
cp "$shm/inject_status.log" "$out/inject_status.log"
cp "$shm/alive.txt" "$out/alive.txt"
rm -rf "$shm"
stop_probe
echo "faults: $(wc -l <"$out/bus.log") frames recorded; driver: $(tail -n 1 "$out/drive.log")"
exit "$status"
