# Manual mode's refusals (sim/tests/drive.rs checks the TCU_ShiftRefused reasons): in M
# at 60 % throttle a DCT refuses a tap that would lug the engine (Up at standstill), one
# while a shift runs, one that would over-rev it (Down fast in 3rd), and any tap in D;
# the taps it honours take one shift each, and it holds the gear in M.
name: manual_refusals
description: M, 60 % throttle; Up at 1.2 (lug), 4.0, 4.3 (shift running) and 7 s, Down at 12 s (over-rev), D at 16 s, Up at 16.5 s (not in M).
duration: 18
events:
  - {at: 0.5, selector: M}
  - {at: 1.0, throttle: 60}
  - {at: 1.2, shift: Up}
  - {at: 4.0, shift: Up}
  - {at: 4.3, shift: Up}
  - {at: 7.0, shift: Up}
  - {at: 12.0, shift: Down}
  - {at: 16.0, selector: D}
  - {at: 16.5, shift: Up}
expect:
  no_tcu_fault: true
  gear_at: [{t: 3.9, gear: 1}, {t: 6.9, gear: 2}, {t: 15.9, gear: 3}]
  upshift: [{after: 4.0, before: 5.5}, {after: 7.0, before: 8.5}]
  engine_rpm_band: [650, 7000]
