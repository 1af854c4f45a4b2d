# Designed by `hydro-iso tune` (worst case over an uncertainty set, linear plant).
# Set: K_ce x[1, 1], K_Q x[1, 1], K_L x[0.8, 1.2], M x[0.9, 1.1], extra delay 0-1 samples; 58 design points at 2000 Hz; plant: config/hydro_iso.yaml.
# Worst case: min|1+L| 0.502 (required 0.5), isolation 5 Hz 93.2 %, 20 Hz 62.4 %; nominal 5 Hz 98.5 %, 20 Hz 79.3 %.
# Peak |T|: worst 4.68, nominal 4.19; worst |T|/|T passive| in 50-150 Hz 1.43; worst valve current per ground motion 5.92 mA/um; active damping needs /machine/imu.
# Verdict: every target met at every design point with min|1+L| >= 0.5.
# Trade-off, required min|1+L| -> worst peak |T|, amplification, isolation 5/20 Hz: 0.3 -> 4.82, 1.44, 95.4/60.7 %; 0.4 -> 4.34, 1.39, 94.0/62.4 %; 0.5 -> 4.68, 1.43, 93.2/62.4 %; 0.6 -> 9.92, 2.06, 90.0/60.0 %.
controller:
  ros__parameters:
    kp: 0.08612157292767131
    ki_per_s: 11413.879519451064
    kd_s: 0.0
    derivative_filter_hz: 200.0
    notch_hz: 90.5472091763047
    notch_width_hz: 98.47821234911952
    notch_depth: 0.0
    feedforward_gain: 82.80262673797696
    feedforward_lead_s: 0.00021786234816049244
    output_limit_v: 10.0
    control_rate_hz: 2000.0
    pinned_limit_s: 0.5
    damping_gain_v_per_m_s2: 0.4613315171189435
    damping_hz: 449.99998864897765
    damping_ratio: 27.925412658598717
    damping_zero_hz: 208.27368675975944
    damping_zero_ratio: 0.3937030142504347
    damping_pole_hz: 459.0919170184366
    damping_pole_ratio: 0.6416699701687842
