# Designed by `hydro-iso tune` (worst case over an uncertainty set, linear plant).
# Set: K_ce x[1, 1], K_Q x[1, 1], K_L x[0.8, 1.2], M x[0.9, 1.1]; 29 design points at 1000 Hz; plant: config/hydro_iso.yaml.
# Worst case: min|1+L| 0.516 (required 0.5), isolation 5 Hz 91.4 %, 20 Hz 60.1 %; nominal 5 Hz 97.6 %, 20 Hz 68.8 %.
# Peak |T|: worst 7.98, nominal 7.40; worst |T|/|T passive| in 50-150 Hz 1.82; active damping needs /machine/imu.
# Verdict: margin met, targets NOT all reachable over the set (worst peak |T| 7.98 (target <= 6), worst amplification in 50-150 Hz 1.82 (target <= 1.5)); the trade-off shows what a smaller margin would buy.
controller:
  ros__parameters:
    kp: 0.010000000000000004
    ki_per_s: 8999.713688264597
    kd_s: 0.0
    derivative_filter_hz: 200.0
    notch_hz: 116.66107918198801
    notch_width_hz: 131.9389643143859
    notch_depth: 0.0018775480079679103
    feedforward_gain: 84.61868779661606
    feedforward_lead_s: 1.2910240052878403e-05
    output_limit_v: 10.0
    control_rate_hz: 1000.0
    pinned_limit_s: 0.5
    damping_gain_v_per_m_s2: 0.19437626701206756
    damping_hz: 358.51445492095036
    damping_ratio: 3.817211945334428
