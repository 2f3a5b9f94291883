#pragma once
// Tool-tip kinematics for arbitrary attitude (thesis eq. 2.20–2.30, full rotation).
//
// Points: A = IMU origin (where f and ω are measured), P = tool tip. Lever arm r = r_{P/A} in body axes,
// constant (rigid tool; default [0, 0, 0.15] m, body z along the tool axis towards the tip). The thesis
// writes r_{A/P} = −r and, in eq. 2.22, replaces it by a small-angle expression in roll/pitch; that is not
// used here: the body-fixed r is rotated by the full C = C_b^n(q).
//
// With ω = ω_nb^b and ω̇ its body-frame derivative (d/dt C = C[ω×], thesis eq. 2.38):
//   position      p_P = p_A + C r                                          (thesis eq. 2.29)
//   velocity      v_P = v_A + C (ω × r)                                    (thesis eq. 2.15, v_{A/P}=0)
//   acceleration  a_P = C (f + ω̇ × r + ω × (ω × r)) + g_n                  (thesis eq. 2.23 and 2.30)
// The last line is eq. 2.23, a_P = f − ω̇×r_{A/P} − ω×(ω×r_{A/P}) + g_b, with r_{A/P} = −r, taken to NED.
// The thesis' tangential and normal terms (eq. 2.24, 2.25) are a_t = ω̇ × r_{A/P} and a_n = ω×(ω×r_{A/P}),
// so that a_P = C (f − a_t − a_n) + g_n (eq. 2.28, 2.30).
#include "tiptrack/common/types.hpp"

namespace tiptrack::nav {

/// The default lever arm: tip 0.15 m along body +z from the IMU origin.
inline Vec3 default_lever_arm() { return Vec3(0.0, 0.0, 0.15); }

/// The body-frame terms of thesis eq. 2.23–2.28, in the thesis' sign convention (r_{A/P} = −r).
struct TipAccelerationTerms {
  Vec3 tangential_b = Vec3::Zero();  ///< a_t = ω̇ × r_{A/P}, eq. 2.24
  Vec3 normal_b = Vec3::Zero();      ///< a_n = ω × (ω × r_{A/P}), eq. 2.25
  Vec3 tip_specific_force_b = Vec3::Zero();  ///< f − a_t − a_n: what an accelerometer at the tip would read
  Vec3 tip_acceleration_n = Vec3::Zero();    ///< a_P = C (f − a_t − a_n) + g_n, eq. 2.30
};

inline Vec3 tip_position(const Vec3& imu_position_n, const Quat& q_nb, const Vec3& lever_arm_b) {
  return imu_position_n + q_nb * lever_arm_b;
}

/// Inverse of tip_position: the IMU point from the tip.
inline Vec3 imu_position_from_tip(const Vec3& tip_position_n, const Quat& q_nb, const Vec3& lever_arm_b) {
  return tip_position_n - q_nb * lever_arm_b;
}

inline Vec3 tip_velocity(const Vec3& imu_velocity_n, const Quat& q_nb, const Vec3& omega_b,
                         const Vec3& lever_arm_b) {
  return imu_velocity_n + q_nb * omega_b.cross(lever_arm_b);
}

inline Vec3 imu_velocity_from_tip(const Vec3& tip_velocity_n, const Quat& q_nb, const Vec3& omega_b,
                                  const Vec3& lever_arm_b) {
  return tip_velocity_n - q_nb * omega_b.cross(lever_arm_b);
}

/// Thesis eq. 2.23–2.30 at one instant from the IMU's specific force f, rate ω and angular acceleration ω̇.
inline TipAccelerationTerms tip_acceleration_terms(const Quat& q_nb, const Vec3& specific_force_b,
                                                   const Vec3& omega_b, const Vec3& omega_dot_b,
                                                   const Vec3& lever_arm_b, const Vec3& gravity_n) {
  const Vec3 r_a_from_p = -lever_arm_b;  // r_{A/P}
  TipAccelerationTerms terms;
  terms.tangential_b = omega_dot_b.cross(r_a_from_p);
  terms.normal_b = omega_b.cross(omega_b.cross(r_a_from_p));
  terms.tip_specific_force_b = specific_force_b - terms.tangential_b - terms.normal_b;
  terms.tip_acceleration_n = q_nb * terms.tip_specific_force_b + gravity_n;
  return terms;
}

inline Vec3 tip_acceleration(const Quat& q_nb, const Vec3& specific_force_b, const Vec3& omega_b,
                             const Vec3& omega_dot_b, const Vec3& lever_arm_b,
                             const Vec3& gravity_n = Vec3(0.0, 0.0, kStandardGravity)) {
  return q_nb * (specific_force_b + omega_dot_b.cross(lever_arm_b) +
                 omega_b.cross(omega_b.cross(lever_arm_b))) +
         gravity_n;
}

// ---- Rates from increments -------------------------------------------------------------------------------
// Δθ_k = ∫ω dt over (t_{k−1}, t_k] is exactly the mean body rate times h_k, located at the interval's
// midpoint to second order. Fitting a straight line through the two mean rates m_{k−1} = Δθ_{k−1}/h_{k−1}
// (at t_{k−1} − h_{k−1}/2) and m_k = Δθ_k/h_k (at t_k − h_k/2), valid for unequal intervals (jitter):
//   slope   s = (m_k − m_{k−1}) / ((h_k + h_{k−1})/2)
//   ω(t_k)  ≈ m_k + s h_k/2          — error O(h²) (exact for ω linear in t); equal h: (3Δθ_k − Δθ_{k−1})/(2h)
//   ω̇(t_k) ≈ s                       — error O(h) at t_k (O(h²) at the midpoint t_k − h/2)
// The same formulas give the specific force from Δv.

/// ω (or f) at the end t_k of the newest interval from the two latest increments.
inline Vec3 rate_at_end(const Vec3& increment, double dt, const Vec3& previous_increment, double previous_dt) {
  const Vec3 mean = increment / dt;
  const Vec3 previous_mean = previous_increment / previous_dt;
  const Vec3 slope = (mean - previous_mean) / (0.5 * (dt + previous_dt));
  return mean + 0.5 * dt * slope;
}

/// ω̇ (or ḟ) from the two latest increments (first order at t_k).
inline Vec3 rate_derivative(const Vec3& increment, double dt, const Vec3& previous_increment,
                            double previous_dt) {
  return (increment / dt - previous_increment / previous_dt) / (0.5 * (dt + previous_dt));
}

}  // namespace tiptrack::nav
