# Defaults for every node, generated from the parameter schema (hydro_iso/core/params.py).
# A test keeps this file equal to the schema: change the schema, then regenerate with
#   .venv/bin/python -c 'import hydro_iso.config as c; c.write_defaults()'
plant:
  ros__parameters:
    mass_kg: 856.0
    piston_area_m2: 0.000318
    total_volume_m3: 3.18e-06
    load_stiffness_n_per_m: 680000000.0
    friction_n_s_per_m: 25000.0
    mount_damping_ratio: 0.02
    bulk_modulus_pa: 1400000000.0
    flow_gain_m3_per_s_per_a: 0.0974
    flow_pressure_coeff_m3_per_s_per_pa: 7.15e-11
    valve_natural_freq_rad_s: 1256.0
    valve_damping_ratio: 0.48
    valve_max_current_a: 0.02
    supply_pressure_pa: 21000000.0
    cavitation_pressure_pa: -100000.0
    laminar_pressure_pa: 100000.0
    stroke_limit_m: 0.0001
    transducer_v_per_m: 8000.0
    valve_driver_a_per_v: 0.002
    valve_input_limit_v: 10.0
    rate_hz: 1000.0
    duration_s: 3.0
    steady_start_s: 1.5
    substeps: 2.0
    machine_accel_sensitivity: 1.0
    machine_accel_noise_m_s2: 0.0
    machine_accel_bandwidth_hz: 0.0
    machine_accel_seed: 2.0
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
    pinned_limit_s: 0.5
    damping_gain_v_per_m_s2: 0.0
    damping_hz: 150.0
    damping_ratio: 0.7
    accel_sensitivity: 1.0
    accel_noise_m_s2: 0.0
    accel_bandwidth_hz: 0.0
    accel_rate_hz: 1000.0
    highpass_hz: 0.1
    highpass_damping: 0.7071
    restart_highpass_hz: 20.0
    restart_relax_s: 4.0
    restart_ramp_s: 0.15
    gap_fill_samples: 1.0
    seed: 1.0
ground_emulator:
  ros__parameters:
    accel_sensitivity: 1.0
    accel_noise_m_s2: 0.0
    accel_bandwidth_hz: 0.0
    accel_rate_hz: 1000.0
    highpass_hz: 0.1
    highpass_damping: 0.7071
    restart_highpass_hz: 20.0
    restart_relax_s: 4.0
    restart_ramp_s: 0.15
    gap_fill_samples: 1.0
    seed: 1.0
