# MicroStrain 3DM-GX1, the thesis' IMU (Parnian 2008, Appendix A "Detailed Specification for MicroStrain IMU").
# Engineering units as named in each key; the loader (core/src/imu/imu_spec.cpp) converts them once to SI.
# Unit-to-unit spreads are 1σ of a zero-mean Gaussian (the nonlinearity is a uniform bound). Every field is
# required; unknown fields are rejected.
#
# Values marked [sheet] are Appendix A; [chosen] fill what the sheet leaves open (TBD or not given).
name: 3dm-gx1
description: MicroStrain 3DM-GX1 (thesis Appendix A), 100 Hz, 16-bit
sample_rate_hz: 100                 # [sheet] update rate (Hz maximum)
sample_jitter_us: 50                # [chosen] 1σ of the sample instants about the 10 ms grid (RS-232 unit)
reference_temperature_c: 25         # [sheet] the sheet's fixed-temperature figures are at 25 °C
thermal_lag_time_constant_s: 120    # [chosen] sensor die vs case, first-order lag of a 75 g enclosed unit

gyro:
  range_dps: 300                    # [sheet] ±300 °/s
  resolution_bits: 16               # [sheet] A/D; LSB = 600/65536 = 0.0092 °/s
  bandwidth_hz: 30                  # [sheet] -3 dB nominal
  arw_deg_per_sqrt_h: 3.5           # [sheet] angle random walk (Allan variance method), continuous density
  # Bias instability B of the Allan convention (ADEV floor = 0.664·B). The sheet's "short term stability,
  # 15 s Allan variance floor" is 0.02 °/s, so B = 0.02 / 0.664 = 0.0301 °/s. It is synthesised as a bank of
  # first-order Gauss–Markov processes (equal σ, correlation times log-spaced over [tau_min, tau_max]), whose
  # σ the loader sets so that the bank's ADEV floor is exactly 0.664·B (see core/.../imu/gauss_markov.hpp:
  # one GM alone has a hump, ADEV peak 0.6174·σ at τ = 1.893·T, not a floor). [chosen] 5 processes over
  # 10–1000 s (equivalent single correlation time √(10·1000) = 100 s) keep the floor flat from ~20 s to
  # ~1000 s, where the ARW (0.0042 °/s at 190 s) and RRW contributions are small.
  bias_instability_dps: 0.0301
  bias_instability_tau_min_s: 10
  bias_instability_tau_max_s: 1000
  bias_instability_processes: 5
  # [chosen] rate random walk K (ADEV = K·√(τ/3)): 4e-4 °/s/√s fills the decay of the GM bank beyond ~1000 s
  # (ADEV rises again, K·√(3600/3) = 0.014 °/s at 1 h) while adding < 2 % at the floor. The sheet's "in-run
  # stability 0.1 °/s after 15 min warm-up" is a peak-to-peak wander over a run, not an Allan coefficient.
  rrw_dps_per_sqrt_s: 4.0e-4
  turn_on_bias_dps: 0.2             # [chosen] sheet: TBD; a typical uncompensated MEMS turn-on spread
  scale_factor_ppm: 5000            # [sheet] 0.5 % (taken as 1σ at T_ref)
  nonlinearity_pct_fs: 0.2          # [sheet] 0.2 % FS: the quadratic term reaches 0.6 °/s at ±300 °/s
  asymmetry_ppm: 500                # [chosen] ± scale-factor asymmetry, 1σ
  non_orthogonality_deg: 0.2        # [sheet] alignment 0.2° (each of the six off-diagonal terms, 1σ)
  mounting_deg: 0.1                 # [chosen] triad-to-body (case) rotation, each of 3 small angles, 1σ
  # [chosen] bias over temperature: sheet 0.7 °/s over -40..+70 °C (±~55 °C from 25 °C): linear 0.01 °/s/°C
  # and quadratic 1e-4 °/s/°C² give ≈ 0.55 + 0.3 °/s at the ends.
  bias_temperature_dps_per_c: [0.01, 1.0e-4]
  scale_factor_temperature_ppm_per_c: [50]   # [chosen] ≈ 0.28 % at +55 °C, inside the sheet's 0.5 % over temp
  bias_hysteresis_dps_per_c_per_s: 0.5       # [chosen] 0.005 °/s at a 0.01 °C/s warm-up rate
  g_sensitivity_dps_per_g: 0.01     # [sheet] 0.01 °/s/g (each of the 9 elements, 1σ)

accel:
  range_g: 5                        # [sheet] ±5 g; LSB = 10 g / 65536 = 0.15 mg
  resolution_bits: 16               # [sheet]
  bandwidth_hz: 50                  # [sheet] -3 dB; at 100 Hz output the model caps it at 45 Hz (< Nyquist)
  vrw_mg_per_sqrt_hz: 0.4           # [sheet] noise 0.4 mg/√Hz rms, continuous density
  bias_instability_mg: 0.301        # [sheet] short-term stability 0.2 mg (15 s Allan floor) / 0.664
  bias_instability_tau_min_s: 10    # [chosen] as for the gyro
  bias_instability_tau_max_s: 1000
  bias_instability_processes: 5
  rrw_mg_per_sqrt_s: 4.0e-3         # [chosen] as for the gyro, 2 % of the floor per √s
  turn_on_bias_mg: 5                # [chosen] sheet: TBD
  scale_factor_ppm: 5000            # [sheet] 0.5 %
  nonlinearity_pct_fs: 0.2          # [sheet] 0.2 % FS = 10 mg at ±5 g
  asymmetry_ppm: 500                # [chosen]
  non_orthogonality_deg: 0.2        # [sheet] alignment 0.2°
  mounting_deg: 0.1                 # [chosen]
  # [chosen] sheet: 10 mg over -40..+70 °C: 0.15 mg/°C and 2e-3 mg/°C² give ≈ 8 + 6 mg at the ends.
  bias_temperature_mg_per_c: [0.15, 2.0e-3]
  scale_factor_temperature_ppm_per_c: [50]   # [chosen]
  bias_hysteresis_mg_per_c_per_s: 5          # [chosen] 0.05 mg at 0.01 °C/s
