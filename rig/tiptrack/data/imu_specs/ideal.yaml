# A perfect IMU: no noise, no drift, no deterministic or thermal errors, no quantization, no bandwidth limit
# and a range wide enough never to saturate. For tests and for runs "without sensor errors".
name: ideal
description: ideal IMU (no errors), 100 Hz
sample_rate_hz: 100
sample_jitter_us: 0
reference_temperature_c: 25
thermal_lag_time_constant_s: 0

gyro:
  range_dps: 1.0e+6
  resolution_bits: 0                # 0 = no quantization
  bandwidth_hz: 0                   # 0 = unlimited
  arw_deg_per_sqrt_h: 0
  bias_instability_dps: 0
  bias_instability_tau_min_s: 100
  bias_instability_tau_max_s: 100
  bias_instability_processes: 1
  rrw_dps_per_sqrt_s: 0
  turn_on_bias_dps: 0
  scale_factor_ppm: 0
  nonlinearity_pct_fs: 0
  asymmetry_ppm: 0
  non_orthogonality_deg: 0
  mounting_deg: 0
  bias_temperature_dps_per_c: []
  scale_factor_temperature_ppm_per_c: []
  bias_hysteresis_dps_per_c_per_s: 0
  g_sensitivity_dps_per_g: 0

accel:
  range_g: 1.0e+4
  resolution_bits: 0
  bandwidth_hz: 0
  vrw_mg_per_sqrt_hz: 0
  bias_instability_mg: 0
  bias_instability_tau_min_s: 100
  bias_instability_tau_max_s: 100
  bias_instability_processes: 1
  rrw_mg_per_sqrt_s: 0
  turn_on_bias_mg: 0
  scale_factor_ppm: 0
  nonlinearity_pct_fs: 0
  asymmetry_ppm: 0
  non_orthogonality_deg: 0
  mounting_deg: 0
  bias_temperature_mg_per_c: []
  scale_factor_temperature_ppm_per_c: []
  bias_hysteresis_mg_per_c_per_s: 0
