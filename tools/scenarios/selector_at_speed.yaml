# The selector moved by mistake at speed (issue 11), at 60 % pedal: R at 40 km/h (in
# the middle of the 1 -> 2 upshift), N at 70 km/h (in 3rd) and R again at 100 km/h
# (in 4th), each time back to D half a second later. Reverse is refused at speed
# (neutral instead); the clutch is let go along a ramp with the engine torque following
# it down, and D engages the gear that fits the road speed and the pedal: never 1st at
# speed (the old TCU took the engine to 8,800 rpm that way).
# Jerk and actuator power are judged from the selector move until the next scheduled
# upshift starts (6.05, 10.33 and 16.29 s in dct-sim; the windows end 0.25 s or more
# before): the upshifts themselves are the paper's, with their own figures.
# The checks leave room for a real-time run over vcan0, which lags dct-sim by a few
# cycles: the last upshift ends at 17.5 s in dct-sim and 5th is checked at 18.5 s;
# 99.3 km/h at the third move is checked against 98.
name: selector_at_speed
description: 60 % pedal; R at 40 km/h, N at 70 km/h, R at 100 km/h, each back to D 0.5 s later.
duration: 19
events:
  - {at: 0.5, selector: D}
  - {at: 1.0, throttle: 60}
  - {at: 4.1, selector: R}
  - {at: 4.6, selector: D}
  - {at: 8.0, selector: N}
  - {at: 8.5, selector: D}
  - {at: 13.9, selector: R}
  - {at: 14.4, selector: D}
expect:
  no_tcu_fault: true
  engine_rpm_band: [650, 7000]  # whenever a gear is in: the engagements included
  min_vehicle_kmh_at: [{t: 4.1, kmh: 38}, {t: 8.0, kmh: 68}, {t: 13.9, kmh: 98}]
  gear_at: [{t: 4.0, gear: 1}, {t: 7.9, gear: 3}, {t: 13.8, gear: 4}, {t: 18.5, gear: 5}]
  gear_sequence: [1, 2, 3, 4, 5]
  # the report's jerk (DCT_VehicleSpeed, 3 Hz zero-phase low-pass); 10 m/s^3 is the
  # comfort bound the closed-loop tests use (sim/tests/engagement.rs)
  peak_jerk: [{after: 4.1, before: 5.8, max: 10}, {after: 8.0, before: 9.88, max: 10}, {after: 13.9, before: 15.58, max: 10}]
  peak_actuator_power: [{after: 4.1, before: 5.8, max: 50}, {after: 8.0, before: 9.88, max: 50}, {after: 13.9, before: 15.58, max: 50}]
