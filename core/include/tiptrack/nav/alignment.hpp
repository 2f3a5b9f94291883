#pragma once
// Initial alignment in the reference holder (thesis §1.3: "the user returns the tool to the reference
// holder to re-establish the origin").
//
// While the tool rests in the holder the accelerometers read only the gravity reaction,
// f_b = C_n^b [0, 0, −g]  ⇒  f_b = g [sin θ, −sin φ cos θ, −cos φ cos θ]  (z-y-x Euler, thesis Fig. 8), so
//   roll  φ = atan2(−f_y, −f_z),   pitch θ = atan2(f_x, √(f_y² + f_z²)),
// from the mean specific force over a static window (f̄ = ΣΔv / Σdt). Gravity says nothing about heading;
// the holder's known orientation supplies the yaw ψ. Velocity is zero and the tip sits at the holder's
// known position, so the IMU point is p_A = p_tip − C r (lever arm r, tip_kinematics.hpp).
#include "tiptrack/common/types.hpp"
#include "tiptrack/nav/strapdown.hpp"
#include "tiptrack/nav/tip_kinematics.hpp"

#include <cstddef>
#include <vector>

namespace tiptrack::nav {

/// What is known about the reference holder, in the navigation frame.
struct HolderReference {
  Vec3 tip_position_n = Vec3::Zero();  ///< where the tool tip sits in the holder
  double heading_rad = 0.0;            ///< yaw ψ of the tool's body frame in the holder
};

struct AlignmentOptions {
  Vec3 lever_arm_b = default_lever_arm();
  double gravity = kStandardGravity;
  /// Reject the window if |f̄| differs from g by more than this fraction (not static, or wrong units).
  double max_gravity_mismatch = 0.05;
};

struct AlignmentResult {
  NavState state;                        ///< initial state of the IMU point (t_ns = end of the window)
  double roll_rad = 0.0, pitch_rad = 0.0, yaw_rad = 0.0;
  Vec3 mean_specific_force_b = Vec3::Zero();
  Vec3 mean_angular_rate_b = Vec3::Zero();  ///< ≈ gyro bias (+ Earth rate) when static; for diagnostics
  double gravity_mismatch = 0.0;            ///< (|f̄| − g) / g
};

/// Roll and pitch (rad) from a mean specific force at rest.
void roll_pitch_from_specific_force(const Vec3& mean_specific_force_b, double& roll_rad, double& pitch_rad);

/// Align from a static window of increments. Throws std::invalid_argument on an empty window, a
/// non-positive total duration or a gravity mismatch beyond the option's limit.
AlignmentResult align_in_holder(const ImuIncrement* increments, std::size_t count,
                                const HolderReference& holder, const AlignmentOptions& options = {});

inline AlignmentResult align_in_holder(const std::vector<ImuIncrement>& increments,
                                       const HolderReference& holder, const AlignmentOptions& options = {}) {
  return align_in_holder(increments.data(), increments.size(), holder, options);
}

/// Same, from the mean specific force and rate already computed (e.g. by the Python side).
AlignmentResult align_from_means(const Vec3& mean_specific_force_b, const Vec3& mean_angular_rate_b,
                                 std::int64_t t_ns, const HolderReference& holder,
                                 const AlignmentOptions& options = {});

}  // namespace tiptrack::nav
