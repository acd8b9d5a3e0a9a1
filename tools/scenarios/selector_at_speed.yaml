# The selector moved by mistake at speed (issue 11), on full throttle: R at 50 km/h
# (in the 1 -> 2 upshift), N at 94 km/h and R again at 134 km/h, each time back to D
# half a second later. Reverse is refused at speed (neutral instead), the clutch is let go
# along a ramp, and D engages the gear that fits the road speed and the pedal: never
# 1st at speed (the old TCU took the engine to 8,800 rpm that way).
name: selector_at_speed
description: full throttle; R at 4 s, N at 9 s, R at 16 s, each back to D 0.5 s later.
duration: 20
events:
  - {at: 0.5, selector: D}
  - {at: 1.0, throttle: 100}
  - {at: 4.0, selector: R}
  - {at: 4.5, selector: D}
  - {at: 9.0, selector: N}
  - {at: 9.5, selector: D}
  - {at: 16.0, selector: R}
  - {at: 16.5, selector: D}
expect:
  no_tcu_fault: true
  engine_rpm_band: [650, 7000]  # whenever a gear is in: the engagements included
  gear_at: [{t: 3.5, gear: 1}, {t: 6.3, gear: 2}, {t: 10.0, gear: 3}, {t: 15.0, gear: 4}]
  gear_sequence: [1, 2, 3, 4, 5]
