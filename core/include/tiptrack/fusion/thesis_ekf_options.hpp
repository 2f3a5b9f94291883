#pragma once
// Options shared by the thesis' filters (§4.1 EKF in its continuous and switch modes, §4.2 modified EKF).
// Every choice the thesis leaves open, or where this implementation departs from it, is a field here with
// the thesis' reading as the documented alternative; docs/fusion-thesis.md lists them with measurements.
#include "tiptrack/common/types.hpp"
#include "tiptrack/fusion/thesis_ekf_mechanization.hpp"
#include "tiptrack/nav/strapdown.hpp"
#include "tiptrack/nav/tip_kinematics.hpp"

namespace tiptrack::fusion {

/// The input noise η of eq. 4.2 (white, continuous-time densities). The thesis' model has no bias states;
/// thesis_noise_from_imu() (filter_factory.hpp) folds the IMU's bias into these densities.
struct ThesisNoise {
  double gyro_density = 1.0e-3;   ///< η2, (rad/s)/√Hz
  double accel_density = 4.0e-3;  ///< η1, (m/s²)/√Hz
};

/// Where the velocity differentiated from vision (eq. 4.4 / 4.24) is taken to hold.
enum class VisionVelocityEpoch {
  kLatestFrame,  ///< at the newer frame, as eq. 4.4 writes it (the chord lags by half a frame interval)
  kMidpoint,     ///< at the middle of the two frames, where the chord is second-order exact
};

struct VisionVelocityOptions {
  bool enabled = true;  ///< eq. 4.4: measure v as well as r
  VisionVelocityEpoch epoch = VisionVelocityEpoch::kLatestFrame;
  /// Added (as σ² I) to the chord's own noise (S_l + S_{l−1})/Δt²: its model error (lag, tremor), m/s.
  double model_sigma_m_s = 0.0;
  /// No velocity from two frames further apart than this (after an occlusion), s.
  double max_baseline_s = 0.5;
};

struct ThesisFilterOptions {
  ThesisPropagation propagation = ThesisPropagation::kStrapdown;
  Vec3 lever_arm_b = nav::default_lever_arm();  ///< tip relative to the IMU origin, body axes (r = r_P/A)
  nav::StrapdownOptions strapdown;               ///< mechanization (gravity, samples, Earth rate, pre-filter)
  ThesisNoise noise;
  VisionVelocityOptions vision_velocity;
  /// Refer the prediction to the measurement's time stamps (frame exposure, chord epochs): the filter keeps
  /// its predictions of the last 1.28 s (thesis_ekf_history.hpp) and compares the measurement with the
  /// prediction at its epoch; H gains −δ I in the velocity columns (δ = now − epoch). The thesis assumes
  /// synchronous data (§4.3); off = the measurement is applied as if taken at the filter's current time.
  bool align_measurement_time = true;
  /// χ² gate on the normalized innovation squared; 0 = off (the thesis does not gate).
  double gate_nis_threshold = 0.0;
};

}  // namespace tiptrack::fusion
