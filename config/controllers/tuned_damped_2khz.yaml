# Designed by `hydro-iso tune` (worst case over an uncertainty set, linear plant).
# Set: K_ce x[1, 1], K_Q x[1, 1], K_L x[0.8, 1.2], M x[0.9, 1.1]; 29 design points at 2000 Hz; plant: config/hydro_iso.yaml.
# Worst case: min|1+L| 0.502 (required 0.5), isolation 5 Hz 93.9 %, 20 Hz 66.1 %; nominal 5 Hz 98.3 %, 20 Hz 79.3 %.
# Peak |T|: worst 4.26, nominal 4.11; worst |T|/|T passive| in 50-150 Hz 1.28; worst valve current per ground motion 4.76 mA/um; active damping needs /machine/imu.
# Verdict: every target met at every design point with min|1+L| >= 0.5.
controller:
  ros__parameters:
    kp: 0.1090871919420919
    ki_per_s: 13553.220485578382
    kd_s: 0.0
    derivative_filter_hz: 200.0
    notch_hz: 107.66669317778502
    notch_width_hz: 158.85449713518844
    notch_depth: 1.3214441068151967e-11
    feedforward_gain: 79.03349525772248
    feedforward_lead_s: 0.00035632995113154826
    output_limit_v: 10.0
    control_rate_hz: 2000.0
    pinned_limit_s: 0.5
    damping_gain_v_per_m_s2: 0.2996741250910601
    damping_hz: 450.00000000000006
    damping_ratio: 89.99995971819592
    damping_zero_hz: 20.000264646641046
    damping_zero_ratio: 0.0884047446460188
    damping_pole_hz: 20.230814438740072
    damping_pole_ratio: 0.5008331767589856
