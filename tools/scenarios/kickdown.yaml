# Kick-down: cruising on light throttle in a high gear, the driver floors the pedal.
# A real DCT answers within a few hundred ms with a power downshift (one or two gears
# down, pre-selected on the idle shaft), never over-revving the engine.
name: kickdown
description: accelerate gently through the gears, ease off, then floor the pedal at 16 s.
duration: 20
events:
  - {at: 0.5, selector: D}
  - {at: 1.0, throttle: 35}
  - {at: 12.0, throttle: {to: 15, over: 1.0}}
  - {at: 16.0, throttle: 100}
expect:
  no_tcu_fault: true
  gear_reached: {gear: 3, before: 14.0}
  downshift: {after: 16.0, before: 17.0}
  engine_rpm_band: [650, 6500]
