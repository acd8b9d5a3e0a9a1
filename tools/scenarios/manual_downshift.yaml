# A manual Down tap soon after an Up tap: the gear below is no longer on the idle shaft
# (the synchroniser preselected the next one up), so the TCU first swaps it back, and
# still completes the downshift within one shift time.
name: manual_downshift
description: M, 40 % throttle; Up at 4 s, Down at 6.5 s, then held in 1st up to the limiter.
duration: 9.5
events:
  - {at: 0.5, selector: M}
  - {at: 1.0, throttle: 40}
  - {at: 4.0, shift: Up}
  - {at: 6.5, shift: Down}
expect:
  no_tcu_fault: true
  gear_at: [{t: 3.9, gear: 1}, {t: 6.4, gear: 2}, {t: 8.0, gear: 1}]
  upshift: [{after: 4.0, before: 5.5}, {after: 7.95, before: 8.5}]  # the second at the limiter
  downshift: {after: 6.5, before: 7.0}
  gear_sequence: [1, 2, 1, 2]
  shift_count: 3
  engine_rpm_band: [650, 7000]  # held in 1st in M until the limiter's upshift at 6400 rpm
