# Wide-open-throttle launch to 100 km/h.  A 1600 kg car with a 250 Nm engine and a
# 6-speed DCT does 0-100 km/h in about 9-10 s, upshifting near the rev limit
# (1->2 about 45, 2->3 about 75 km/h at full throttle) without over-revving.
name: full_throttle_launch
description: D, then 100 % throttle from standstill until well past 100 km/h.
duration: 18
events:
  - {at: 0.5, selector: D}
  - {at: 1.0, throttle: 100}
expect:
  no_tcu_fault: true
  gear_reached: [{gear: 2, before: 6.0}, {gear: 3, before: 10.0}]
  min_vehicle_kmh_at: {t: 14.0, kmh: 100}
  shift_count: {min: 2, max: 4}
  engine_rpm_band: [700, 6500]
