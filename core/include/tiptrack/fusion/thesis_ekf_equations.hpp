#pragma once
// The algebra of the thesis' EKFs (Parnian 2008, §2.2.5 and §4.1–4.2) in one place, on the 4-vector
// quaternion q = [q1 q2 q3 q4] = [w x y z] (Hamilton, q1 scalar, body → navigation as everywhere here).
//
//  C_b^n(q)   eq. 2.39, the homogeneous quadratic form (equal to the rotation matrix for |q| = 1). The
//             filters differentiate this form, as the thesis' printed Jacobians do.
//  Q(q)       eq. 2.45, left multiplication: q ⊗ p = Q(q) p.
//  Λ(ω)       eq. 2.45, q̇ = ½ Λ q = ½ q ⊗ [0, ω] (so Λ is the right multiplication by [0, ω]).
//  ∂(C a)/∂q  eq. 4.7 (also 4.20 and 4.23 with Δa and α in place of a), 3×4. The thesis prints it as a
//             6×2 array: rows 1–3 are the columns ∂/∂q1, ∂/∂q2 and rows 4–6 the columns ∂/∂q3, ∂/∂q4 of the
//             3×4 matrix. Two of the 24 printed entries are wrong (derived by hand from eq. 2.39, checked
//             against central differences in core/tests/test_thesis_ekf_jacobian.cpp):
//               row 2, ∂/∂q1: printed  q4 a1 + q1 a2 − q4 a3,  correct  q4 a1 + q1 a2 − q2 a3;
//               row 2, ∂/∂q4: printed  q1 a1 − q4 a2 − q1 a3,  correct  q1 a1 − q4 a2 + q3 a3.
//             dcm_times_vector_jacobian() is the correct matrix; ..._as_printed() reproduces the thesis.
//  α = Ω a    eq. after 4.22, α = ω × a. Printed: [−ω3 a2 + ω2 a3, ω3 a1 − ω1 a2, ω2 a1 + ω1 a2]; rows 2 and 3
//             are wrong (ω × a = [ω2 a3 − ω3 a2, ω3 a1 − ω1 a3, ω1 a2 − ω2 a1]).
//
// Attitude errors as small rotation vectors δθ in body axes (q_true = q ⊗ exp(δθ), rotation.hpp):
//   δq = ½ Q(q) [0; δθ]   and, for |q| = 1,   δθ = 2 [Q(q)ᵀ δq]_{2..4}.
#include "tiptrack/common/types.hpp"

namespace tiptrack::fusion {

using Vec4 = Eigen::Vector4d;
using Mat4 = Eigen::Matrix4d;
using Mat34 = Eigen::Matrix<double, 3, 4>;
using Mat43 = Eigen::Matrix<double, 4, 3>;

inline Vec4 wxyz(const Quat& q) { return Vec4(q.w(), q.x(), q.y(), q.z()); }
inline Quat quat_from_wxyz(const Vec4& q) { return Quat(q[0], q[1], q[2], q[3]); }

/// C_b^n(q), thesis eq. 2.39 (homogeneous: C(s q) = s² C(q)).
inline Mat3 thesis_dcm(const Vec4& q) {
  const double q1 = q[0], q2 = q[1], q3 = q[2], q4 = q[3];
  Mat3 c;
  c << q1 * q1 + q2 * q2 - q3 * q3 - q4 * q4, 2.0 * (q2 * q3 - q1 * q4), 2.0 * (q2 * q4 + q1 * q3),
      2.0 * (q2 * q3 + q1 * q4), q1 * q1 - q2 * q2 + q3 * q3 - q4 * q4, 2.0 * (q3 * q4 - q1 * q2),
      2.0 * (q2 * q4 - q1 * q3), 2.0 * (q3 * q4 + q1 * q2), q1 * q1 - q2 * q2 - q3 * q3 + q4 * q4;
  return c;
}

/// Q(q), thesis eq. 2.45: q ⊗ p = Q(q) p.
inline Mat4 quaternion_left_matrix(const Vec4& q) {
  Mat4 m;
  m << q[0], -q[1], -q[2], -q[3],
       q[1], q[0], -q[3], q[2],
       q[2], q[3], q[0], -q[1],
       q[3], -q[2], q[1], q[0];
  return m;
}

/// Λ(ω), thesis eq. 2.45: ½ Λ(ω) q = ½ q ⊗ [0, ω].
inline Mat4 quaternion_rate_matrix(const Vec3& omega) {
  Mat4 m;
  m << 0.0, -omega.x(), -omega.y(), -omega.z(),
       omega.x(), 0.0, omega.z(), -omega.y(),
       omega.y(), -omega.z(), 0.0, omega.x(),
       omega.z(), omega.y(), -omega.x(), 0.0;
  return m;
}

/// ∂(C(q) a)/∂q of eq. 2.39, 3×4 (thesis eq. 4.7 with its two typos corrected, see the header).
inline Mat34 dcm_times_vector_jacobian(const Vec4& q, const Vec3& a) {
  const double q1 = q[0], q2 = q[1], q3 = q[2], q4 = q[3];
  const double a1 = a[0], a2 = a[1], a3 = a[2];
  Mat34 j;
  j << q1 * a1 - q4 * a2 + q3 * a3, q2 * a1 + q3 * a2 + q4 * a3, -q3 * a1 + q2 * a2 + q1 * a3, -q4 * a1 - q1 * a2 + q2 * a3,
       q4 * a1 + q1 * a2 - q2 * a3, q3 * a1 - q2 * a2 - q1 * a3, q2 * a1 + q3 * a2 + q4 * a3, q1 * a1 - q4 * a2 + q3 * a3,
      -q3 * a1 + q2 * a2 + q1 * a3, q4 * a1 + q1 * a2 - q2 * a3, -q1 * a1 + q4 * a2 - q3 * a3, q2 * a1 + q3 * a2 + q4 * a3;
  return 2.0 * j;
}

/// Thesis eq. 4.7 exactly as printed (its 6×2 array read back into 3×4), typos included. For tests and docs.
inline Mat34 dcm_times_vector_jacobian_as_printed(const Vec4& q, const Vec3& a) {
  const double q1 = q[0], q2 = q[1], q3 = q[2], q4 = q[3];
  const double a1 = a[0], a2 = a[1], a3 = a[2];
  Mat34 j;
  j << q1 * a1 - q4 * a2 + q3 * a3, q2 * a1 + q3 * a2 + q4 * a3, -q3 * a1 + q2 * a2 + q1 * a3, -q4 * a1 - q1 * a2 + q2 * a3,
       q4 * a1 + q1 * a2 - q4 * a3, q3 * a1 - q2 * a2 - q1 * a3, q2 * a1 + q3 * a2 + q4 * a3, q1 * a1 - q4 * a2 - q1 * a3,
      -q3 * a1 + q2 * a2 + q1 * a3, q4 * a1 + q1 * a2 - q2 * a3, -q1 * a1 + q4 * a2 - q3 * a3, q2 * a1 + q3 * a2 + q4 * a3;
  return 2.0 * j;
}

/// α = Ω a of the equation after 4.22, as printed (rows 2 and 3 wrong); the correct value is ω × a.
inline Vec3 thesis_alpha_as_printed(const Vec3& w, const Vec3& a) {
  return Vec3(-w[2] * a[1] + w[1] * a[2], w[2] * a[0] - w[0] * a[1], w[1] * a[0] + w[0] * a[1]);
}

/// [0; I₃], the embedding of a 3-vector as a pure quaternion.
inline Mat43 pure_quaternion_embedding() {
  Mat43 e = Mat43::Zero();
  e.bottomRows<3>().setIdentity();
  return e;
}

/// ∂q/∂δθ = ½ Q(q) [0; I] for q_true = q ⊗ exp(δθ).
inline Mat43 quaternion_from_attitude_jacobian(const Vec4& q) {
  return 0.5 * quaternion_left_matrix(q) * pure_quaternion_embedding();
}

/// ∂δθ/∂q = 2 [Q(q)ᵀ]_{rows 2..4} (valid for |q| = 1).
inline Mat34 attitude_from_quaternion_jacobian(const Vec4& q) {
  return 2.0 * pure_quaternion_embedding().transpose() * quaternion_left_matrix(q).transpose();
}

/// Covariance of q from the covariance of a body-frame rotation-vector error (rank 3).
inline Mat4 quaternion_covariance_from_attitude(const Vec4& q, const Mat3& attitude_covariance) {
  const Mat43 j = quaternion_from_attitude_jacobian(q);
  return j * attitude_covariance * j.transpose();
}

/// Covariance of the body-frame rotation-vector error from the covariance of q.
inline Mat3 attitude_covariance_from_quaternion(const Vec4& q, const Mat4& quaternion_covariance) {
  const Mat34 j = attitude_from_quaternion_jacobian(q);
  return j * quaternion_covariance * j.transpose();
}

}  // namespace tiptrack::fusion
