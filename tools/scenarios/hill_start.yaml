# Hill start on an 8 % grade: held on the brake in D, the driver releases the brake
# and applies 35 % throttle 0.3 s later.  A DCT pulls away without stalling or a
# fault and upshifts once the car is moving, as on the flat only later.
name: hill_start
description: grade 8 %, D on the brake, release, 35 % throttle, pull away uphill.
duration: 14
start: {grade: 8, brake: 60}
events:
  - {at: 0.5, selector: D}
  - {at: 2.0, brake: 0}
  - {at: 2.3, throttle: 35}
expect:
  no_tcu_fault: true
  gear_reached: [{gear: 1, before: 1.5}, {gear: 2, before: 12.0}]
  min_vehicle_kmh_at: {t: 7.0, kmh: 8}
  engine_rpm_band: [650, 5000]
