#pragma once
// The state of TipTrack's error-state EKF (eskf.hpp): the nominal state, the error-state layout with its
// optional blocks, and the two operations that connect them (inject an error, measure the error between two
// nominal states).
//
// Nominal state (what the strapdown mechanization carries, plus the sensor and rig parameters):
//   p, v   position and velocity of the IMU point A, NED (m, m/s)
//   q_nb   attitude, body → NED
//   b_g    gyro bias (rad/s),  b_a accelerometer bias (m/s²)
//   s_g    gyro scale-factor errors (dimensionless, gain 1 + s), s_a accelerometer scale-factor errors
//   t_d    camera–IMU time offset (s): a camera time stamp t_cam refers to the IMU-clock instant t_cam + t_d
//   r      tip lever arm, body axes (m): p_tip = p + C r
// Error state δx, true = nominal ⊕ δx:
//   δp = p − p̂, δv = v − v̂, δb = b − b̂, δs = s − ŝ, δt_d = t_d − t̂_d, δr = r − r̂ (additive) and the attitude
//   error φ in the NAVIGATION frame, C = exp([φ×]) Ĉ (q = exp(φ) ⊗ q̂). The navigation-frame form makes
//   φ̇ independent of φ (no −[ω×] block), which keeps the propagation cheap (eskf_model.hpp).
// Layout: the five core blocks always (indices 0–14), then the optional blocks that are switched on, packed
// in the order gyro scale, accel scale, time offset, lever arm; at most 25 error states. Matrices are
// fixed-size 25×25 (no allocation); the active n×n top-left corner is used.
#include "tiptrack/common/rotation.hpp"
#include "tiptrack/common/types.hpp"
#include "tiptrack/nav/strapdown.hpp"
#include "tiptrack/nav/tip_kinematics.hpp"

namespace tiptrack::fusion {

inline constexpr int kEskfCoreStates = 15;
inline constexpr int kEskfMaxStates = 25;

/// Offsets of the core blocks.
namespace eskf_index {
inline constexpr int kPosition = 0;
inline constexpr int kVelocity = 3;
inline constexpr int kAttitude = 6;
inline constexpr int kGyroBias = 9;
inline constexpr int kAccelBias = 12;
}  // namespace eskf_index

using EskfVector = Eigen::Matrix<double, kEskfMaxStates, 1>;
using EskfMatrix = Eigen::Matrix<double, kEskfMaxStates, kEskfMaxStates>;

/// Which optional blocks the filter estimates.
struct EskfBlocks {
  bool gyro_scale = false;
  bool accel_scale = false;
  bool time_offset = false;
  bool lever_arm = false;
};

/// Where each block sits in the error state (−1: not estimated) and the active dimension n.
struct EskfLayout {
  int gyro_scale = -1;
  int accel_scale = -1;
  int time_offset = -1;
  int lever_arm = -1;
  int dimension = kEskfCoreStates;

  static EskfLayout from(const EskfBlocks& blocks);
};

struct EskfNominal {
  nav::NavState imu;                  ///< p, v, q_nb of the IMU point and the epoch time
  Vec3 omega_b = Vec3::Zero();        ///< body rate at the epoch (corrected), for the tip velocity
  Vec3 tip_acceleration_n = Vec3::Zero();  ///< over the last interval, for measurements between epochs
  Vec3 gyro_bias = Vec3::Zero();
  Vec3 accel_bias = Vec3::Zero();
  Vec3 gyro_scale = Vec3::Zero();
  Vec3 accel_scale = Vec3::Zero();
  double time_offset_s = 0.0;
  Vec3 lever_arm_b = nav::default_lever_arm();

  Vec3 tip_position() const { return imu.position + imu.q_nb * lever_arm_b; }
  Vec3 tip_velocity() const { return imu.velocity + imu.q_nb * omega_b.cross(lever_arm_b); }
};

/// nominal ⊕ δx (the first layout.dimension entries of δx are used).
void inject_error(EskfNominal& nominal, const EskfVector& error, const EskfLayout& layout);

/// a ⊖ b: the error δx with a = b ⊕ δx (to first order in the attitude), entries beyond n zero.
EskfVector error_between(const EskfNominal& a, const EskfNominal& b, const EskfLayout& layout);

/// ∂p_tip/∂δx (3 × 25, zero beyond n): I for δp, −[(Ĉr̂)×] for φ, Ĉ for δr.
Eigen::Matrix<double, 3, kEskfMaxStates> tip_position_jacobian(const EskfNominal& nominal, const EskfLayout& layout);

}  // namespace tiptrack::fusion
