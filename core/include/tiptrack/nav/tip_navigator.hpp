#pragma once
// The tool-tip navigator: the strapdown mechanization of the IMU point A plus the exact interval-integral
// form of thesis eq. 2.23 for the tip P.
//
// Derivation. With C = C_b^n, Ċ = C[ω×] (thesis eq. 2.38) and a rigid lever arm r (tip_kinematics.hpp):
//   a_P = C f + g_n + C(ω̇ × r + ω × (ω × r))                               (eq. 2.23 in NED, eq. 2.30)
// and  d/dt [C (ω × r)] = C [ω×](ω × r) + C (ω̇ × r) = C (ω × (ω × r) + ω̇ × r),
// so the lever-arm part of eq. 2.23 integrates exactly over (t_{k−1}, t_k]:
//   v_P,k = v_P,k−1 + ∫(C f + g_n) dt + C_k (ω_k × r) − C_{k−1} (ω_{k−1} × r)
//         = v_P,k−1 + (v_A,k − v_A,k−1) + C_k (ω_k × r) − C_{k−1} (ω_{k−1} × r).
// The same identity one level down, ∫ C (ω × r) dt = ∫ Ċ r dt = (C_k − C_{k−1}) r, gives the position:
//   p_P,k = p_P,k−1 + (p_A,k − p_A,k−1) + (C_k − C_{k−1}) r,
// so the tip position needs neither ω nor ω̇ (no differentiation of noisy gyro data), and stays consistent
// with p_A + C r at every step (the sums telescope; tests check this to rounding). The tip velocity needs
// ω at the interval ends, estimated from the increments to O(h²) (rate_at_end in tip_kinematics.hpp).
#include "tiptrack/nav/strapdown.hpp"
#include "tiptrack/nav/tip_kinematics.hpp"

namespace tiptrack::nav {

struct TipState {
  std::int64_t t_ns = 0;
  Vec3 position = Vec3::Zero();
  Vec3 velocity = Vec3::Zero();
  Vec3 omega_b = Vec3::Zero();  ///< the ω estimate at t_k used for the velocity
};

class TipNavigator {
 public:
  /// Start from the IMU point's state and the body rate at t_0 (zero for a tool at rest).
  TipNavigator(const NavState& imu_initial, const Vec3& lever_arm_b = default_lever_arm(),
               const Vec3& initial_omega_b = Vec3::Zero(), const StrapdownOptions& options = {});

  /// Start from the tip's position and velocity (the IMU point follows via the lever arm).
  static TipNavigator from_tip(std::int64_t t_ns, const Vec3& tip_position_n, const Vec3& tip_velocity_n,
                               const Quat& q_nb, const Vec3& lever_arm_b = default_lever_arm(),
                               const Vec3& initial_omega_b = Vec3::Zero(),
                               const StrapdownOptions& options = {});

  void prime(const ImuIncrement& previous) { strapdown_.prime(previous); }

  const TipState& update(const ImuIncrement& increment);

  const TipState& tip() const { return tip_; }
  const NavState& imu_state() const { return strapdown_.state(); }
  const Strapdown& strapdown() const { return strapdown_; }
  const Vec3& lever_arm_b() const { return lever_arm_b_; }

 private:
  Strapdown strapdown_;
  Vec3 lever_arm_b_;
  TipState tip_;
  Vec3 lever_velocity_n_;  // C_{k−1}(ω_{k−1} × r) from the previous step
};

}  // namespace tiptrack::nav
