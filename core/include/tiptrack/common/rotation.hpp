#pragma once
// Rotation helpers on Hamilton quaternions (q_nb maps body to navigation: v_n = q_nb * v_b * q_nb^-1).
#include "tiptrack/common/types.hpp"

#include <algorithm>
#include <cmath>

namespace tiptrack {

/// [v×], the skew-symmetric cross-product matrix: skew(a) * b == a.cross(b).
inline Mat3 skew(const Vec3& v) {
  Mat3 m;
  m << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return m;
}

/// Quaternion of the rotation vector φ (axis·angle): q = [cos(|φ|/2), sin(|φ|/2) φ/|φ|].
/// Uses the Taylor series below 1e-4 rad so that the result is exact to double precision near zero.
inline Quat quat_from_rotvec(const Vec3& phi) {
  const double angle_sq = phi.squaredNorm();
  double w, s;  // s = sin(|φ|/2)/|φ|
  if (angle_sq < 1e-8) {
    w = 1.0 - angle_sq / 8.0 + angle_sq * angle_sq / 384.0;
    s = 0.5 - angle_sq / 48.0 + angle_sq * angle_sq / 3840.0;
  } else {
    const double angle = std::sqrt(angle_sq);
    w = std::cos(0.5 * angle);
    s = std::sin(0.5 * angle) / angle;
  }
  return Quat(w, s * phi.x(), s * phi.y(), s * phi.z());
}

/// Rotation vector of a unit quaternion (inverse of quat_from_rotvec), angle in [0, π].
inline Vec3 rotvec_from_quat(const Quat& q_in) {
  const Quat q = q_in.w() < 0.0 ? Quat(-q_in.w(), -q_in.x(), -q_in.y(), -q_in.z()) : q_in;
  const Vec3 v = q.vec();
  const double s = v.norm();
  if (s < 1e-8) return 2.0 * v / q.w() * (1.0 - s * s / (3.0 * q.w() * q.w()));
  return 2.0 * std::atan2(s, q.w()) / s * v;
}

/// Angle (rad) of the rotation between two attitudes: |rotvec(a^-1 b)|.
inline double rotation_angle_between(const Quat& a, const Quat& b) {
  return rotvec_from_quat(a.conjugate() * b).norm();
}

/// Small-angle attitude error δθ such that q_true ≈ q_est ⊗ exp(δθ) (body-frame error), for metrics.
inline Vec3 attitude_error_body(const Quat& q_est, const Quat& q_true) {
  return rotvec_from_quat(q_est.conjugate() * q_true);
}

/// C_b^n from roll φ, pitch θ, yaw ψ (aerospace z-y-x sequence; thesis Fig. 8).
inline Quat quat_from_euler(double roll, double pitch, double yaw) {
  return Quat(Eigen::AngleAxisd(yaw, Vec3::UnitZ()) * Eigen::AngleAxisd(pitch, Vec3::UnitY()) *
              Eigen::AngleAxisd(roll, Vec3::UnitX()));
}

/// Roll, pitch, yaw of C_b^n (z-y-x), radians.
inline Vec3 euler_from_quat(const Quat& q) {
  const Mat3 c = q.toRotationMatrix();
  const double pitch = std::asin(std::clamp(-c(2, 0), -1.0, 1.0));
  return Vec3(std::atan2(c(2, 1), c(2, 2)), pitch, std::atan2(c(1, 0), c(0, 0)));
}

}  // namespace tiptrack
