#pragma once
// Options of TipTrack's error-state EKF (eskf.hpp): process noise (from the IMU model's noise densities),
// initial uncertainties of the sensor and rig states, the optional blocks, gating and the delay handling.
//
// Process noise, continuous-time densities, SI (DESIGN.md §3: each says which kind it is):
//   white noise     N_g (rad/s)/√Hz, N_a (m/s²)/√Hz: angle / velocity random walk, Q = N² h per step
//   bias drift      the bias instability, given by the model as one equivalent first-order Gauss–Markov
//                   process (stationary σ, correlation time T; imu::TriadNoiseDensities), plus the rate random
//                   walk K. BiasModel::kRandomWalk (default) keeps the nominal bias constant between updates
//                   and lets its error grow as a random walk of density √(2σ²/T + K²), the short-term growth
//                   of that GM plus the RRW: right for the constant part of a bias (turn-on residual) and
//                   conservative only beyond T (≈ 100 s for the 3DM-GX1). BiasModel::kGaussMarkov makes the
//                   nominal bias and its error decay with e^{−h/T} and drives it with 2σ²/T + K²: right for a
//                   purely GM bias, wrong for a constant one.
//   The model's GM bank (n processes of σ_i² = σ²/n over [T_min, T_max], imu_error_model.hpp) drifts faster
//   at short times than its one-process summary: Σ 2σ_i²/T_i > 2σ²/T_geo, 2.93× in variance for the
//   3DM-GX1's 5 over 10–1000 s. A random walk of density q bounds the bank's PSD Σ 2σ_i² T_i/(1 + (ωT_i)²)
//   = Σ (2σ_i²/T_i) · ω²/(ω² + T_i⁻²) · ω⁻² ≤ (Σ 2σ_i²/T_i) ω⁻² at every ω iff q² ≥ Σ 2σ_i²/T_i (the sup is
//   reached as ω → ∞, i.e. over short horizons, the ones between camera frames). EskfOptions::from_imu(
//   densities, spec) therefore takes the drift density √(Σ 2σ_i²/T_i + K²) from the spec's bank
//   (bank_drift_density); from_imu(densities) alone, without the bank, keeps the one-process summary, and
//   bias_drift_inflation multiplies either when wanted (1 = as computed).
#include "tiptrack/fusion/eskf_state.hpp"
#include "tiptrack/imu/imu_error_model.hpp"
#include "tiptrack/nav/strapdown.hpp"

#include <memory>

namespace tiptrack::fusion {

enum class BiasModel { kRandomWalk, kGaussMarkov };

/// Continuous-time process noise of the error state (densities; see above).
struct EskfNoise {
  double gyro_white = 0.0;         ///< (rad/s)/√Hz
  double accel_white = 0.0;        ///< (m/s²)/√Hz
  double gyro_bias_drift = 0.0;    ///< (rad/s)/√s
  double accel_bias_drift = 0.0;   ///< (m/s²)/√s
  double gyro_bias_correlation_time_s = 0.0;   ///< T, used by BiasModel::kGaussMarkov
  double accel_bias_correlation_time_s = 0.0;
  BiasModel bias_model = BiasModel::kRandomWalk;
  double gyro_scale_drift = 0.0;   ///< 1/√s (0: constant)
  double accel_scale_drift = 0.0;  ///< 1/√s
  double time_offset_drift = 0.0;  ///< s/√s
  double lever_arm_drift = 0.0;    ///< m/√s

  /// From the IMU model's summary: white densities, √(2σ²/T + K²)·inflation for the bias drift, T.
  static EskfNoise from_imu(const imu::ImuNoiseDensities& densities, BiasModel model = BiasModel::kRandomWalk,
                            double bias_drift_inflation = 1.0);
};

/// √(Σ 2σ_i²/T_i + K²) of a triad's GM bank (σ_i² = σ_bank²/n, T_i log-spaced over the spec's [T_min, T_max],
/// imu/gauss_markov.hpp) plus its rate random walk K: the random-walk density that bounds the bank's PSD.
double bank_drift_density(const imu::TriadNoiseDensities& triad, const imu::TriadSpec& spec);

/// 1σ at reset of the states that TipInitialState does not cover.
struct EskfInitialUncertainty {
  double gyro_bias_sigma = 0.0;    ///< rad/s; from_imu: the GM stationary σ (a calibrated unit)
  double accel_bias_sigma = 0.0;   ///< m/s²
  double gyro_scale_sigma = 1e-3;  ///< dimensionless
  double accel_scale_sigma = 1e-3;
  double time_offset_sigma_s = 2e-3;
  double lever_arm_sigma_m = 1e-3;
};

struct EskfOptions {
  EskfNoise noise;
  EskfInitialUncertainty initial;
  EskfBlocks blocks;
  /// Nominal values at reset.
  Vec3 lever_arm_b = nav::default_lever_arm();
  double time_offset_s = 0.0;
  Vec3 gyro_bias = Vec3::Zero();
  Vec3 accel_bias = Vec3::Zero();
  /// Unit vector in body axes from the tip towards the shaft marker (the tool axis, away from the tip).
  Vec3 shaft_axis_b = Vec3(0.0, 0.0, -1.0);
  /// The mechanization (the band-pass pre-filter must stay off: the filter needs gravity in the model).
  nav::StrapdownOptions strapdown;
  /// If set, every increment is first corrected with this calibrated model (ImuErrorModel::correct, with the
  /// temperature rate from consecutive increments); otherwise increments are taken as already corrected.
  std::shared_ptr<const imu::ImuErrorModel> calibration;
  /// χ² gate: reject an innovation whose NIS exceeds the χ²_dof quantile of this probability (≥ 1: no gate).
  double gate_probability = 0.9999;
  /// A measurement up to this far AFTER the newest IMU epoch is applied there by extrapolation (s).
  double max_extrapolation_s = 0.02;
  /// Snapshots for the replay of delayed measurements are kept every this many epochs (1 = each epoch).
  int snapshot_stride = 1;
  /// Sensor ranges (0 = not checked). An epoch whose increment reaches 99.5 % of a range on any axis was
  /// clipped: the true rate (force) is beyond the range by an unknown amount, which the filter covers by
  /// adding (σ h)² to the attitude (velocity) block for that epoch, σ = saturated_*_sigma. Without it a clipped
  /// 330 °/s swing drives the filter off by tens of centimetres (test_eskf_integrity).
  double gyro_range_rad_s = 0.0;
  double accel_range_m_s2 = 0.0;
  double saturated_rate_sigma_rad_s = 0.5;
  double saturated_force_sigma_m_s2 = 5.0;

  /// Noise and bias sigmas from an IMU model (noise_densities()), a calibrated unit.
  static EskfOptions from_imu(const imu::ImuNoiseDensities& densities);
  /// The same with the bias drift bounding the spec's GM bank (see top) and the sensor ranges of the spec
  /// (saturation check).
  static EskfOptions from_imu(const imu::ImuNoiseDensities& densities, const imu::ImuSpec& spec);
};

}  // namespace tiptrack::fusion
