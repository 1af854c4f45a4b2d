# Designed by `hydro-iso tune` (worst case over an uncertainty set, linear plant).
# Set: K_ce x[1, 1], K_Q x[1, 1], K_L x[0.8, 1.2], M x[0.9, 1.1]; 29 design points at 2000 Hz; plant: config/hydro_iso.yaml.
# Worst case: min|1+L| 0.502 (required 0.5), isolation 5 Hz 95.8 %, 20 Hz 73.0 %; nominal 5 Hz 99.7 %, 20 Hz 86.3 %.
# Peak |T|: worst 4.73, nominal 4.36; worst |T|/|T passive| in 50-150 Hz 1.50; active damping needs /machine/imu.
# Verdict: every target met at every design point with min|1+L| >= 0.5.
controller:
  ros__parameters:
    kp: 0.638374259374161
    ki_per_s: 14673.742655990314
    kd_s: 0.0
    derivative_filter_hz: 200.0
    notch_hz: 115.56566038510644
    notch_width_hz: 207.05521962219407
    notch_depth: 0.05564762952453964
    feedforward_gain: 84.81837885969767
    feedforward_lead_s: 0.0006748017311783822
    output_limit_v: 10.0
    control_rate_hz: 2000.0
    pinned_limit_s: 0.5
    damping_gain_v_per_m_s2: 0.28763811507977
    damping_hz: 213.7757872105031
    damping_ratio: 3.4881122430572566
