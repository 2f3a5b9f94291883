#pragma once
// Pose algebra on a generic scalar S (double or Jet2): 3-vectors, Hamilton quaternions, elementary rotations,
// and the conversion of a Jet2 pose into a KinematicState with exact rates.
//
// Angular rate and acceleration from the quaternion derivatives (q unit, q_nb body -> nav):
//   q̇ = ½ q ⊗ [0, ω_b]                     =>  ω_b  = 2·vec(q* ⊗ q̇)
//   d/dt(q* ⊗ q̇) = q̇* ⊗ q̇ + q* ⊗ q̈,  and q̇* ⊗ q̇ = |q̇|² is a pure scalar (p* ⊗ p = |p|² for any p),
//   so                                        ω̇_b  = 2·vec(q* ⊗ q̈).
// The trajectories build q as a product of unit quaternions whose components are sin/cos of smooth angles, so
// |q| = 1 holds identically in t and the formulas above are exact.
#include "tiptrack/common/types.hpp"
#include "tiptrack/sim/jet2.hpp"

#include <array>
#include <cmath>

namespace tiptrack::sim {

template <class S>
using JetVec3 = std::array<S, 3>;

template <class S>
struct JetQuat {
  S w, x, y, z;
};

template <class S>
JetVec3<S> promote(const Vec3& v) {
  return {S(v.x()), S(v.y()), S(v.z())};
}

template <class S>
JetQuat<S> promote(const Quat& q) {
  return {S(q.w()), S(q.x()), S(q.y()), S(q.z())};
}

template <class S>
JetVec3<S> operator+(const JetVec3<S>& a, const JetVec3<S>& b) {
  return {a[0] + b[0], a[1] + b[1], a[2] + b[2]};
}

template <class S>
JetVec3<S> cross(const JetVec3<S>& a, const JetVec3<S>& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}

/// Hamilton product a ⊗ b.
template <class S>
JetQuat<S> operator*(const JetQuat<S>& a, const JetQuat<S>& b) {
  return {a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z, a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
          a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x, a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w};
}

template <class S>
JetQuat<S> conjugate(const JetQuat<S>& q) {
  return {q.w, -q.x, -q.y, -q.z};
}

/// Rotation by `angle` about the fixed unit `axis`: [cos(angle/2), sin(angle/2)·axis]. Smooth for every angle.
template <class S>
JetQuat<S> axis_angle(const Vec3& axis, const S& angle) {
  using std::cos;
  using std::sin;
  const S half = 0.5 * angle;
  const S s = sin(half);
  return {cos(half), s * axis.x(), s * axis.y(), s * axis.z()};
}

/// The z-y-x (yaw, pitch, roll) attitude Rz(ψ) ⊗ Ry(θ) ⊗ Rx(φ) = C_b^n (thesis Fig. 8). Generating the
/// attitude forward this way has no singularity: only the inverse map (q -> Euler) is singular at θ = ±90°.
template <class S>
JetQuat<S> euler_zyx(const S& roll, const S& pitch, const S& yaw) {
  return axis_angle(Vec3::UnitZ(), yaw) * axis_angle(Vec3::UnitY(), pitch) * axis_angle(Vec3::UnitX(), roll);
}

/// v_n = q ⊗ [0, v] ⊗ q*, written as v + 2w (u × v) + 2 u × (u × v) with u = vec(q) (unit q).
template <class S, class V>
JetVec3<S> rotate(const JetQuat<S>& q, const V& v_in) {
  const JetVec3<S> v{S(v_in[0]), S(v_in[1]), S(v_in[2])};
  const JetVec3<S> u{q.x, q.y, q.z};
  const JetVec3<S> t = cross(u, v);
  const JetVec3<S> t2 = {2.0 * t[0], 2.0 * t[1], 2.0 * t[2]};
  const JetVec3<S> ut = cross(u, t2);
  return {v[0] + q.w * t2[0] + ut[0], v[1] + q.w * t2[1] + ut[1], v[2] + q.w * t2[2] + ut[2]};
}

/// A pose on scalar S: the position of one point of the tool in nav (NED) and the attitude q_nb.
template <class S>
struct JetPose {
  JetVec3<S> position;
  JetQuat<S> q_nb;
};

/// Exact kinematics from a pose evaluated on Jet2::variable(t).
inline KinematicState kinematic_state_from_jets(const JetPose<Jet2>& pose) {
  KinematicState s;
  for (int i = 0; i < 3; ++i) {
    s.position[i] = pose.position[i].v;
    s.velocity[i] = pose.position[i].d;
    s.acceleration[i] = pose.position[i].dd;
  }
  const JetQuat<Jet2>& q = pose.q_nb;
  const JetQuat<double> q0{q.w.v, q.x.v, q.y.v, q.z.v};
  const JetQuat<double> q1{q.w.d, q.x.d, q.y.d, q.z.d};
  const JetQuat<double> q2{q.w.dd, q.x.dd, q.y.dd, q.z.dd};
  const JetQuat<double> rate = conjugate(q0) * q1;   // ω_b = 2 vec(q* ⊗ q̇)
  const JetQuat<double> accel = conjugate(q0) * q2;  // ω̇_b = 2 vec(q* ⊗ q̈)
  s.q_nb = Quat(q0.w, q0.x, q0.y, q0.z);
  s.omega_b = Vec3(2.0 * rate.x, 2.0 * rate.y, 2.0 * rate.z);
  s.omega_dot_b = Vec3(2.0 * accel.x, 2.0 * accel.y, 2.0 * accel.z);
  return s;
}

}  // namespace tiptrack::sim
