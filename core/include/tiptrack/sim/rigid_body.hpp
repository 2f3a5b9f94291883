#pragma once
// Rigid-body transfer of kinematics between two points of the tool (thesis §2.2.3, eq. 2.10, 2.15, 2.20
// with the full rotation C = C_b^n and no relative motion inside the body, (v_A/P)_xyz = (a_A/P)_xyz = 0).
#include "tiptrack/common/types.hpp"

namespace tiptrack::sim {

/// Kinematics of the body point at offset `offset_b` (body axes) from the point described by `state`:
///   p' = p + C d,  v' = v + C(ω × d),  a' = a + C(ω̇ × d + ω × (ω × d)).
/// Attitude, ω_b and ω̇_b are those of the rigid body and are unchanged.
KinematicState offset_point_state(const KinematicState& state, const Vec3& offset_b);

/// The IMU origin A from the tip P, with tip_offset_b = r_P/A, the tip relative to the IMU in body axes
/// (default tool: [0, 0, 0.15] m):  p_A = p_P − C r,  v_A = v_P − C(ω × r),  a_A = a_P − C(ω̇ × r + ω × (ω × r))
/// (thesis eq. 2.10, 2.15, 2.20 with r_A/P = −C r).
KinematicState imu_point_state(const KinematicState& tip, const Vec3& tip_offset_b);

/// The inverse transfer: the tip P from the IMU origin A.
KinematicState tip_point_state(const KinematicState& imu, const Vec3& tip_offset_b);

}  // namespace tiptrack::sim
