# Manual mode: selector M, paddle taps (DRV_ShiftRequest Up/Down for 100 ms).  In M a
# DCT holds the gear the driver chose (no automatic upshift at the schedule's speeds)
# and answers each tap with one shift within about a second.
name: manual_paddles
description: M, 25 % throttle; Up at 4 s and 7 s, Down at 10 s.
duration: 13
events:
  - {at: 0.5, selector: M}
  - {at: 1.0, throttle: 25}
  - {at: 4.0, shift: Up}
  - {at: 7.0, shift: Up}
  - {at: 10.0, shift: Down}
expect:
  no_tcu_fault: true
  gear_at: [{t: 3.9, gear: 1}, {t: 6.5, gear: 2}, {t: 9.5, gear: 3}, {t: 12.5, gear: 2}]
  upshift: [{after: 4.0, before: 5.0}, {after: 7.0, before: 8.0}]
  downshift: {after: 10.0, before: 11.0}
  gear_sequence: [1, 2, 3, 2]
  shift_count: 3
  engine_rpm_band: [650, 6000]
