# Sixteen runs of the paper's 1 -> 2 upshift, for the tests of `dct-sim sweep` and `merge`
# (sim/tests/sweep_cli.rs) and as a first example: two throttles, two kiss-point errors,
# two torque-phase lengths, and a clutch worn to its limit in half of them.
name: upshift_small
description: 1 -> 2 upshift, 16 combinations.
scenario: ../scenarios/paper_upshift.yaml
vary:
  throttle: [20, 30]
  kiss_error_rad: [-0.2, 0.2]
  torque_phase_s: [0.15, 0.25]
  wear_mm: [0, 0.15]
pass:
  completed: true
  peak_jerk_m_s3: {max: 10}
  peak_power_w: {max: 50}
