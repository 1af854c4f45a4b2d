# Designed by `hydro-iso tune` (worst case over an uncertainty set, linear plant).
# Set: K_ce x[1, 1], K_Q x[1, 1], K_L x[0.8, 1.2], M x[0.9, 1.1]; 29 design points at 2000 Hz; plant: config/hydro_iso.yaml.
# Worst case: min|1+L| 0.502 (required 0.5), isolation 5 Hz 90.0 %, 20 Hz 64.5 %; nominal 5 Hz 96.4 %, 20 Hz 79.3 %.
# Peak |T|: worst 2.48, nominal 2.15; worst |T|/|T passive| in 50-150 Hz 0.74; active damping needs /machine/imu.
# Verdict: every target met at every design point with min|1+L| >= 0.5.
controller:
  ros__parameters:
    kp: 2.999999999999789
    ki_per_s: 9118.559247771096
    kd_s: 0.0
    derivative_filter_hz: 200.0
    notch_hz: 71.6232570391123
    notch_width_hz: 71.20764633377296
    notch_depth: 1.0292642208268332e-14
    feedforward_gain: 79.31834279582786
    feedforward_lead_s: 0.000817855419817926
    output_limit_v: 10.0
    control_rate_hz: 2000.0
    pinned_limit_s: 0.5
    damping_gain_v_per_m_s2: 1.5977658353933022
    damping_hz: 188.4408378121465
    damping_ratio: 89.9999999999832
    damping_zero_hz: 169.00675287391954
    damping_zero_ratio: 0.3620264230736715
    damping_pole_hz: 625.9888352470736
    damping_pole_ratio: 2.999999999999971
