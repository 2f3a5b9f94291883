#include "tiptrack/nav/tip_navigator.hpp"

namespace tiptrack::nav {

TipNavigator::TipNavigator(const NavState& imu_initial, const Vec3& lever_arm_b, const Vec3& initial_omega_b,
                           const StrapdownOptions& options)
    : strapdown_(imu_initial, options), lever_arm_b_(lever_arm_b) {
  const NavState& imu = strapdown_.state();
  tip_.t_ns = imu.t_ns;
  tip_.position = tip_position(imu.position, imu.q_nb, lever_arm_b_);
  lever_velocity_n_ = imu.q_nb * initial_omega_b.cross(lever_arm_b_);
  tip_.velocity = imu.velocity + lever_velocity_n_;
  tip_.omega_b = initial_omega_b;
}

TipNavigator TipNavigator::from_tip(std::int64_t t_ns, const Vec3& tip_position_n, const Vec3& tip_velocity_n,
                                    const Quat& q_nb, const Vec3& lever_arm_b, const Vec3& initial_omega_b,
                                    const StrapdownOptions& options) {
  NavState imu;
  imu.t_ns = t_ns;
  imu.q_nb = q_nb.normalized();
  imu.position = imu_position_from_tip(tip_position_n, imu.q_nb, lever_arm_b);
  imu.velocity = imu_velocity_from_tip(tip_velocity_n, imu.q_nb, initial_omega_b, lever_arm_b);
  return TipNavigator(imu, lever_arm_b, initial_omega_b, options);
}

const TipState& TipNavigator::update(const ImuIncrement& increment) {
  const Vec3 imu_position_previous = strapdown_.state().position;
  const Vec3 imu_velocity_previous = strapdown_.state().velocity;
  const NavState& imu = strapdown_.update(increment);
  const StrapdownStep& step = strapdown_.last_step();

  // ω at t_k from the two latest increments (O(h²)); without history, the interval's mean rate (O(h)).
  const Vec3 omega = step.previous_dt > 0.0
                         ? rate_at_end(step.delta_theta, step.dt, step.previous_delta_theta, step.previous_dt)
                         : Vec3(step.delta_theta / step.dt);
  const Vec3 lever_velocity = step.c_current * omega.cross(lever_arm_b_);

  // Exact interval integrals of eq. 2.23 (derivation in the header).
  tip_.position += (imu.position - imu_position_previous) + (step.c_current - step.c_previous) * lever_arm_b_;
  tip_.velocity += (imu.velocity - imu_velocity_previous) + lever_velocity - lever_velocity_n_;
  tip_.omega_b = omega;
  tip_.t_ns = imu.t_ns;
  lever_velocity_n_ = lever_velocity;
  return tip_;
}

}  // namespace tiptrack::nav
