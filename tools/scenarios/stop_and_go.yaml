# Stop-and-go traffic: three cycles of pulling away to town speed, braking to a stop
# and waiting.  A DCT downshifts as the car slows, is back in 1st at standstill (ready
# to pull away), keeps the engine from stalling and pulls away again each time.
name: stop_and_go
description: three cycles of 30 % throttle for 5 s, brake 40 % to a stop, wait, pull away.
duration: 37
events:
  - {at: 0.5, selector: D}
  # cycle 1 (t = 1 .. 13)
  - {at: 1.0, throttle: 30}
  - {at: 6.0, throttle: 0}
  - {at: 6.5, brake: {to: 40, over: 0.5}}
  - {at: 11.0, brake: 0}
  # cycle 2 (t = 13 .. 25)
  - {at: 13.0, throttle: 30}
  - {at: 18.0, throttle: 0}
  - {at: 18.5, brake: {to: 40, over: 0.5}}
  - {at: 23.0, brake: 0}
  # cycle 3 (t = 25 .. 37)
  - {at: 25.0, throttle: 30}
  - {at: 30.0, throttle: 0}
  - {at: 30.5, brake: {to: 40, over: 0.5}}
  - {at: 35.0, brake: 0}
expect:
  no_tcu_fault: true
  max_vehicle_kmh: 60
  gear_at: [{t: 10.8, gear: 1}, {t: 22.8, gear: 1}, {t: 34.8, gear: 1}]
  min_vehicle_kmh_at: [{t: 5.5, kmh: 15}, {t: 17.5, kmh: 15}, {t: 29.5, kmh: 15}]
  shift_count: {min: 3}
  engine_rpm_band: [600, 5000]
