# Designed by `hydro-iso tune` (worst case over an uncertainty set, linear plant).
# Set: K_ce x[1, 1], K_Q x[1, 1], K_L x[0.8, 1.2], M x[0.9, 1.1]; 29 design points at 1000 Hz; plant: config/hydro_iso.yaml.
# Worst case: min|1+L| 0.502 (required 0.5), isolation 5 Hz 92.0 %, 20 Hz 62.6 %; nominal 5 Hz 97.1 %, 20 Hz 75.1 %.
# Peak |T|: worst 5.60, nominal 4.98; worst |T|/|T passive| in 50-150 Hz 1.50; active damping needs /machine/imu.
# Verdict: margin met, targets NOT all reachable over the set (worst peak |T| 5.60 (target <= 6), worst amplification in 50-150 Hz 1.50 (target <= 1.5)); the trade-off shows what a smaller margin would buy.
controller:
  ros__parameters:
    kp: 0.045260562765597576
    ki_per_s: 11523.276006513157
    kd_s: 0.0
    derivative_filter_hz: 200.0
    notch_hz: 96.7055160554309
    notch_width_hz: 90.97203171043589
    notch_depth: 0.0
    feedforward_gain: 77.44358550657763
    feedforward_lead_s: 0.0007849746046921518
    output_limit_v: 10.0
    control_rate_hz: 1000.0
    pinned_limit_s: 0.5
    damping_gain_v_per_m_s2: 0.3620636468239605
    damping_hz: 283.57686020477377
    damping_ratio: 90.0
    damping_zero_hz: 48.29191694415735
    damping_zero_ratio: 0.5812831773968639
    damping_pole_hz: 467.3758200120897
    damping_pole_ratio: 0.6767711373631613
