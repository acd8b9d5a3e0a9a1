# The paper's 1 -> 2 upshift (tools/scenarios/paper_upshift.yaml) over 1000 combinations:
# the driver's throttle, a kiss-point error the TCU does not know about, and the TCU's
# torque-phase length. `dct-sim sweep tools/sweeps/upshift_1000.yaml` (tools/bench-sweep
# times it on one thread and on all).
name: upshift_1000
description: 1 -> 2 upshift over throttle, kiss-point error and torque-phase length.
scenario: ../scenarios/paper_upshift.yaml
vary:
  throttle: {from: 15, to: 35, steps: 10}
  kiss_error_rad: {from: -0.3, to: 0.3, steps: 10}
  torque_phase_s: {from: 0.12, to: 0.30, steps: 10}
pass:
  completed: true
  peak_jerk_m_s3: {max: 10}
  peak_power_w: {max: 50}
  shift_s: {max: 1.5}
