#include "tiptrack/fusion/thesis_ekf_mechanization.hpp"

#include "tiptrack/common/rotation.hpp"
#include "tiptrack/fusion/thesis_ekf_equations.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace tiptrack::fusion {

ThesisMechanization::ThesisMechanization(ThesisPropagation propagation, const Vec3& lever_arm_b,
                                         const nav::StrapdownOptions& strapdown_options)
    : propagation_(propagation), lever_arm_b_(lever_arm_b), strapdown_options_(strapdown_options) {
  prefilter_enabled_ = strapdown_options.prefilter.enabled;
  prefilter_options_ = strapdown_options.prefilter;
  gravity_n_ = prefilter_enabled_ ? Vec3::Zero() : strapdown_options.gravity_n;
  strapdown_options_.prefilter.enabled = false;  // applied in step(), before either form
  strapdown_options_.gravity_n = gravity_n_;
  // Validates samples etc. early (the navigator is otherwise built at the first step).
  nav::Strapdown check({}, strapdown_options_);
  (void)check;
}

void ThesisMechanization::reset(const Vec3& initial_omega_b) {
  history_count_ = 0;
  omega_b_ = initial_omega_b;
  navigator_.reset();
  prefilter_.reset();
  step_ = ThesisMechanizationStep{};
}

void ThesisMechanization::push_history(const ImuIncrement& increment) {
  for (int i = nav::kMaxPreviousIntervals - 1; i > 0; --i) history_[i] = history_[i - 1];
  history_[0] = increment;
  if (history_count_ < nav::kMaxPreviousIntervals) ++history_count_;
}

void ThesisMechanization::rebuild_navigator(const TipKinematicState& start) {
  navigator_.emplace(nav::TipNavigator::from_tip(start.t_ns, start.position_n, start.velocity_n, start.q_nb,
                                                 lever_arm_b_, omega_b_, strapdown_options_));
  for (int i = history_count_ - 1; i >= 0; --i) navigator_->prime(history_[i]);
}

const ThesisMechanizationStep& ThesisMechanization::step(const TipKinematicState& start,
                                                         const ImuIncrement& raw_increment) {
  const double h = raw_increment.dt;
  if (!(h > 0.0)) throw std::invalid_argument("ThesisMechanization::step: increment dt must be positive (got " +
                                              std::to_string(h) + ")");
  ImuIncrement increment = raw_increment;
  if (prefilter_enabled_) {
    if (!prefilter_) prefilter_.emplace(1.0 / h, prefilter_options_.highpass_hz, prefilter_options_.lowpass_hz);
    increment = prefilter_->apply(raw_increment);
  }

  const Quat q_start = start.q_nb.normalized();
  const Mat3 c_start = q_start.toRotationMatrix();
  step_.dt = h;
  step_.q_start = q_start;

  if (propagation_ == ThesisPropagation::kStrapdown) {
    // Continue the navigator when the filter left the state where the last step ended (to rounding: the
    // navigator keeps the IMU point and re-derives the tip, 1e-16 m apart); rebuild it after an update.
    const bool continues = navigator_ && navigator_->tip().t_ns == start.t_ns &&
                           (navigator_->tip().position - start.position_n).norm() <= 1e-12 &&
                           (navigator_->tip().velocity - start.velocity_n).norm() <= 1e-12 &&
                           (navigator_->imu_state().q_nb.coeffs() - q_start.coeffs()).norm() <= 1e-14;
    if (!continues) rebuild_navigator(TipKinematicState{start.t_ns, start.position_n, start.velocity_n, q_start});
    const nav::TipState before = navigator_->tip();
    const nav::TipState& after = navigator_->update(increment);
    step_.delta_position_n = after.position - before.position;
    step_.delta_velocity_n = after.velocity - before.velocity;
    step_.q_end = navigator_->imu_state().q_nb;
    step_.end_omega_b = after.omega_b;
    step_.omega_b = rotvec_from_quat(q_start.conjugate() * step_.q_end) / h;
    step_.tip_specific_force_b = c_start.transpose() * (step_.delta_velocity_n / h - gravity_n_);
  } else {
    // Thesis eq. 4.12 with a from eq. 2.23 (tip_kinematics.hpp), interval means of the IMU output.
    Vec3 delta_theta = increment.delta_theta;
    if (strapdown_options_.earth_rate) {
      const double lat = strapdown_options_.latitude_rad;
      const Vec3 earth_rate_n = kEarthRate * Vec3(std::cos(lat), 0.0, -std::sin(lat));
      delta_theta -= c_start.transpose() * earth_rate_n * h;
    }
    const Vec3 omega = delta_theta / h;
    const Vec3 specific_force = increment.delta_velocity / h;
    Vec3 omega_dot = Vec3::Zero();
    if (history_count_ > 0) {
      omega_dot = nav::rate_derivative(increment.delta_theta, h, history_[0].delta_theta, history_[0].dt);
    }
    const nav::TipAccelerationTerms terms =
        nav::tip_acceleration_terms(q_start, specific_force, omega, omega_dot, lever_arm_b_, gravity_n_);
    step_.tip_specific_force_b = terms.tip_specific_force_b;
    step_.delta_position_n = h * start.velocity_n;
    step_.delta_velocity_n = h * (c_start * terms.tip_specific_force_b + gravity_n_);
    const Vec4 q_next = (Mat4::Identity() + 0.5 * h * quaternion_rate_matrix(omega)) * wxyz(q_start);
    step_.q_end = quat_from_wxyz(q_next).normalized();
    step_.omega_b = omega;
    step_.end_omega_b =
        history_count_ > 0 ? nav::rate_at_end(increment.delta_theta, h, history_[0].delta_theta, history_[0].dt)
                           : omega;
  }
  omega_b_ = step_.end_omega_b;
  push_history(increment);
  return step_;
}

}  // namespace tiptrack::fusion
