# Designed by `hydro-iso tune` (worst case over an uncertainty set, linear plant).
# Set: K_ce x[1, 1], K_Q x[1, 1], K_L x[0.8, 1.2], M x[0.9, 1.1], extra delay 0-1 samples; 58 design points at 1000 Hz; plant: config/hydro_iso.yaml.
# Worst case: min|1+L| 0.502 (required 0.5), isolation 5 Hz 94.4 %, 20 Hz 60.0 %; nominal 5 Hz 99.2 %, 20 Hz 80.2 %.
# Peak |T|: worst 10.14, nominal 9.94; worst |T|/|T passive| in 50-150 Hz 2.54; worst valve current per ground motion 5.94 mA/um; active damping needs /machine/imu.
# Verdict: margin met, targets NOT all reachable over the set (worst peak |T| 10.14 (target <= 6), worst amplification in 50-150 Hz 2.54 (target <= 1.5)); the trade-off shows what a smaller margin would buy (min|1+L| >= 0.3: worst peak 9.74, amplification 2.43).
# Trade-off, required min|1+L| -> worst peak |T|, amplification, isolation 5/20 Hz: 0.3 -> 9.74, 2.43, 95.2/60.0 %; 0.4 -> 9.82, 2.46, 95.5/60.0 %; 0.5 -> 10.14, 2.54, 94.4/60.0 %; 0.6 -> 12.22, 2.91, 90.0/60.0 %.
controller:
  ros__parameters:
    kp: 0.1655755587920194
    ki_per_s: 11772.531472049142
    kd_s: 0.0
    derivative_filter_hz: 200.0
    notch_hz: 120.82903413544808
    notch_width_hz: 139.6384830344175
    notch_depth: 0.4023258592967588
    feedforward_gain: 87.96860449200449
    feedforward_lead_s: 0.0006106385401972237
    output_limit_v: 10.0
    control_rate_hz: 1000.0
    pinned_limit_s: 0.5
    damping_gain_v_per_m_s2: 0.16055598859384404
    damping_hz: 442.7239849205172
    damping_ratio: 74.00999750037082
    damping_zero_hz: 108.42284888227618
    damping_zero_ratio: 0.37295437301328427
    damping_pole_hz: 361.1603461036352
    damping_pole_ratio: 0.5425634988610434
