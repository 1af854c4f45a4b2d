# Designed by `hydro-iso tune` (worst case over an uncertainty set, linear plant).
# Set: K_ce x[1, 1], K_Q x[1, 1], K_L x[0.8, 1.2], M x[0.9, 1.1]; 29 design points at 1000 Hz; plant: config/hydro_iso.yaml.
# Worst case: min|1+L| 0.502 (required 0.5), isolation 5 Hz 92.5 %, 20 Hz 63.1 %; nominal 5 Hz 97.6 %, 20 Hz 75.1 %.
# Peak |T|: worst 6.36, nominal 5.56; worst |T|/|T passive| in 50-150 Hz 1.59; worst valve current per ground motion 4.63 mA/um; active damping needs /machine/imu.
# Verdict: margin met, targets NOT all reachable over the set (worst peak |T| 6.36 (target <= 6), worst amplification in 50-150 Hz 1.59 (target <= 1.5)); the trade-off shows what a smaller margin would buy.
controller:
  ros__parameters:
    kp: 0.07734560156623477
    ki_per_s: 11660.723199678017
    kd_s: 0.0
    derivative_filter_hz: 200.0
    notch_hz: 97.31558310751223
    notch_width_hz: 92.85201630695484
    notch_depth: 6.143788318826094e-09
    feedforward_gain: 78.91734902454692
    feedforward_lead_s: 0.0006537869456368435
    output_limit_v: 10.0
    control_rate_hz: 1000.0
    pinned_limit_s: 0.5
    damping_gain_v_per_m_s2: 0.3327712168562297
    damping_hz: 438.7795066199265
    damping_ratio: 38.516205189912846
    damping_zero_hz: 138.58191702220566
    damping_zero_ratio: 0.5098084550251093
    damping_pole_hz: 379.90133078374527
    damping_pole_ratio: 0.5710947011962889
