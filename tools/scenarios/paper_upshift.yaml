# The paper's manoeuvre (Liu et al. 2017, Figure 21): launch in 1st at 25 % throttle,
# then the clutch-to-clutch 1 -> 2 upshift (schedule: about 17.5-19 km/h at 25 %).
name: paper_upshift
description: P, then D, then 25 % throttle held; launch in 1st and upshift to 2nd.
duration: 10
events:
  - {at: 0.5, selector: D}
  - {at: 1.0, throttle: 25}
expect:
  no_tcu_fault: true
  gear_at: {t: 1.5, gear: 1}
  gear_reached: {gear: 2, before: 8.0}
  upshift: {after: 1.0, before: 8.0}
  shift_count: {min: 1, max: 2}
  engine_rpm_band: [600, 4000]
