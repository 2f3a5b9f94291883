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
#include "tiptrack/fusion/consistency_monitor.hpp"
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

/// How the ESKF re-initializes from vision when it finds itself inconsistent with its fixes (consistency
/// monitor: consistency_monitor.hpp; the procedure and its derivation: eskf.hpp, "Re-initialization").
struct EskfReinitialization {
  /// Fixes used for the velocity must lie within this span (s); otherwise the filter keeps its own velocity
  /// with velocity_sigma_m_s.
  double max_fix_span_s = 0.5;
  /// The motion's acceleration that a velocity from two fixes leaves out (m/s²): the chord is the velocity at
  /// the middle of its interval, a·Δt/2 off at its end. 5 m/s² covers hand-3d (peaks of 3–4 m/s² at the tip).
  double acceleration_allowance_m_s2 = 5.0;
  /// σ of the velocity when no pair of fixes is recent enough (m/s).
  double velocity_sigma_m_s = 0.2;
  /// σ of the rotation about the tool axis when the attitude is rebuilt from the shaft direction and gravity
  /// (rad): gravity's direction is taken from the mean specific force of the last gravity_window_s, which
  /// the hand's mean acceleration over that window tilts by ≈ |ā|/g (0.3 m/s² → 0.03 rad).
  double about_shaft_sigma_rad = 0.05;
  double gravity_window_s = 0.5;
  /// A shaft direction older than this (s) before the fix is not used; the own attitude is then kept.
  double max_shaft_age_s = 0.5;
  /// σ of the biases after a re-initialization (0: the initial σ). An inconsistency that the fixes keep
  /// showing is most often the calibration itself (a scale factor 1 % off turns gravity into a 10 mg
  /// accelerometer bias, 33σ of a calibrated 3DM-GX1's 0.3 mg), which a filter re-started with the calibrated
  /// σ can never learn: it re-initializes again and again. So the re-initialized filter is told what an
  /// uncalibrated unit may carry; EskfOptions::from_imu(densities, spec) takes it from the spec,
  /// √(turn-on² + (scale factor · g)²) for the accelerometer and √(turn-on² + (scale factor · 1 rad/s)²) for
  /// the gyro (1 rad/s: a hand's typical rate). The estimates then converge from the next fixes (the bound,
  /// and with it the alarm, stays up until they have).
  double gyro_bias_sigma = 0.0;
  double accel_bias_sigma = 0.0;
  /// Bias drift densities from the first re-initialization until the next reset() (0: unchanged). A scale
  /// error s is a bias s·f that moves as the specific force turns in the body axes: at the hand's rate ω it
  /// changes by ≈ s·g·ω per second (accelerometer) and s·α per second for the gyro at an angular acceleration
  /// α; from_imu(densities, spec) takes s = the spec's scale-factor σ, ω = 1 rad/s, α = 5 rad/s² (a hand).
  double gyro_bias_drift = 0.0;   ///< (rad/s)/√s
  double accel_bias_drift = 0.0;  ///< (m/s²)/√s
  /// From the first re-initialization on, also estimate the scale factors of both triads (the error states
  /// of EskfBlocks::gyro_scale / accel_scale switched on, if they were not), with these σ (0: the initial σ
  /// of EskfInitialUncertainty). The calibration's own error states are the model of a wrong calibration;
  /// from_imu(densities, spec) switches this on with the spec's scale-factor σ (0.5 % for the 3DM-GX1). The
  /// larger kernel costs throughput only after a re-initialization (eskf_covariance.hpp: 15 → 25 states).
  bool estimate_scale_factors = false;
  double gyro_scale_sigma = 0.0;
  double accel_scale_sigma = 0.0;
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
  /// Consistency with the tip fixes (NIS window, gated run) and what happens when it fails.
  ConsistencyOptions consistency;
  EskfReinitialization reinitialization;

  /// Noise and bias sigmas from an IMU model (noise_densities()), a calibrated unit.
  static EskfOptions from_imu(const imu::ImuNoiseDensities& densities);
  /// The same with the bias drift bounding the spec's GM bank (see top) and the sensor ranges of the spec
  /// (saturation check).
  static EskfOptions from_imu(const imu::ImuNoiseDensities& densities, const imu::ImuSpec& spec);
};

}  // namespace tiptrack::fusion
