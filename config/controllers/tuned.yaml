# This project's design for a 1 kHz control rate with one sample of computation delay
# (found by constrained search on the linearised sampled loop; see docs/controller.md):
# PI on the error behind a notch at the 142 Hz machine mode, plus feedforward of the command
# with a 0.36 ms lead that offsets the valve lag and the sample delay.
# Linear-plant figures at 1 kHz (`hydro-iso transmissibility`): GM 7.7 dB, PM 69 deg,
# |T| 5 Hz 0.014, 20 Hz 0.22, peak 12.5 at 144 Hz.
controller:
  ros__parameters:
    kp: 0.364
    ki_per_s: 13970.0
    kd_s: 0.0
    derivative_filter_hz: 200.0
    notch_hz: 160.0
    notch_width_hz: 114.0
    notch_depth: 0.038
    feedforward_gain: 80.6
    feedforward_lead_s: 0.00036
    output_limit_v: 10.0
    control_rate_hz: 1000.0
