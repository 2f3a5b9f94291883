#include "tiptrack/fusion/thesis_ekf.hpp"

#include "tiptrack/fusion/thesis_ekf_update.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace tiptrack::fusion {

ThesisEkf::ThesisEkf(const ThesisEkfOptions& options)
    : options_(options),
      mechanization_(options.filter.propagation, options.filter.lever_arm_b, options.filter.strapdown),
      vision_(options.filter.vision_velocity),
      last_nis_(std::numeric_limits<double>::quiet_NaN()) {
  validate_thesis_filter_options(options.filter, "ThesisEkfOptions.filter");
  if (!(options.continuous_hold_limit_s > 0.0)) {
    throw std::invalid_argument("ThesisEkfOptions.continuous_hold_limit_s must be positive (got " +
                                std::to_string(options.continuous_hold_limit_s) + ")");
  }
  reset(TipInitialState{});
}

ThesisEkf::Covariance ThesisEkf::transition_matrix(const Vec4& q, const Vec3& a, const Vec3& omega, double dt) {
  Covariance phi = Covariance::Identity();
  phi.block<3, 3>(0, 3) = dt * Mat3::Identity();                          // ṙ = v
  phi.block<3, 4>(3, 6) = dt * dcm_times_vector_jacobian(q, a);           // ∂(C a)/∂q, eq. 4.7
  phi.block<4, 4>(6, 6) += 0.5 * dt * quaternion_rate_matrix(omega);      // ½ Λ, eq. 4.6
  return phi;
}

ThesisEkf::Covariance ThesisEkf::process_noise(const Vec4& q, const ThesisNoise& noise, double dt) {
  Covariance qd = Covariance::Zero();
  // C R1 Cᵀ = R1 for isotropic R1 (eq. 4.3, G's velocity block C_b^n).
  qd.block<3, 3>(3, 3) = noise.accel_density * noise.accel_density * dt * Mat3::Identity();
  // ¼ Q(q) [0; R2] Q(q)ᵀ (eq. 4.3, G's attitude block ½ Q(q)).
  qd.block<4, 4>(6, 6) =
      quaternion_covariance_from_attitude(q, noise.gyro_density * noise.gyro_density * dt * Mat3::Identity());
  return qd;
}

void ThesisEkf::reset(const TipInitialState& initial) {
  t_ns_ = initial.t_ns;
  const Quat q = initial.q_nb.normalized();
  x_.segment<3>(0) = initial.tip_position_n;
  x_.segment<3>(3) = initial.tip_velocity_n;
  x_.segment<4>(6) = wxyz(q);
  p_.setZero();
  p_.block<3, 3>(0, 0) = initial.position_sigma_m * initial.position_sigma_m * Mat3::Identity();
  p_.block<3, 3>(3, 3) = initial.velocity_sigma_m_s * initial.velocity_sigma_m_s * Mat3::Identity();
  p_.block<4, 4>(6, 6) = quaternion_covariance_from_attitude(
      wxyz(q), initial.attitude_sigma_rad * initial.attitude_sigma_rad * Mat3::Identity());
  mechanization_.reset(initial.omega_b);
  vision_.reset();
  history_.clear();
  history_.push(t_ns_, x_.segment<6>(0));
  has_held_ = false;
  held_uses_left_ = 0;
  has_last_frame_ = false;
  imu_dt_ = 0.0;
  last_nis_ = std::numeric_limits<double>::quiet_NaN();
  last_nis_dof_ = 0;
  update_count_ = 0;
}

void ThesisEkf::propagate(const ImuIncrement& increment) {
  const Vec4 q = x_.segment<4>(6);
  const TipKinematicState start{t_ns_, x_.segment<3>(0), x_.segment<3>(3), quat_from_wxyz(q)};
  const ThesisMechanizationStep& step = mechanization_.step(start, increment);
  const double h = step.dt;
  const Covariance phi = transition_matrix(wxyz(step.q_start), step.tip_specific_force_b, step.omega_b, h);
  p_ = phi * p_ * phi.transpose() + process_noise(wxyz(step.q_start), options_.filter.noise, h);
  p_ = 0.5 * (p_ + p_.transpose());
  x_.segment<3>(0) += step.delta_position_n;
  x_.segment<3>(3) += step.delta_velocity_n;
  x_.segment<4>(6) = wxyz(step.q_end);
  t_ns_ = increment.t_ns;
  imu_dt_ = h;
  history_.push(t_ns_, x_.segment<6>(0));

  if (options_.mode != ThesisEkfMode::kContinuous || !has_held_) return;
  if (options_.continuous_noise == ContinuousNoise::kContinuousTime) {
    if (held_uses_left_ > 0) {
      --held_uses_left_;
      apply_measurement(held_, held_noise_scale_);
    }
  } else if (ns_to_seconds(t_ns_ - held_.position_t_ns) <= options_.continuous_hold_limit_s) {
    apply_measurement(held_, 1.0);
  }
}

UpdateOutcome ThesisEkf::update_tip_position(const TipPositionMeasurement& measurement) {
  const ThesisVisionMeasurement m = vision_.add(measurement);
  double noise_scale = 1.0;
  if (options_.mode == ThesisEkfMode::kContinuous) {
    held_ = m;
    has_held_ = true;
    if (options_.continuous_noise == ContinuousNoise::kContinuousTime) {
      // S·T_v/T_i per application, T_v/T_i applications (this one included). Without a frame interval yet
      // (first frame) or an IMU interval, the frame is applied once with S.
      const double frame_interval = has_last_frame_ ? ns_to_seconds(measurement.t_ns - last_frame_t_ns_) : 0.0;
      const int uses = frame_interval > 0.0 && imu_dt_ > 0.0
                           ? std::max(1, static_cast<int>(std::lround(frame_interval / imu_dt_)))
                           : 1;
      held_noise_scale_ = static_cast<double>(uses);
      held_uses_left_ = uses - 1;
      noise_scale = held_noise_scale_;
    }
  }
  const UpdateOutcome outcome = apply_measurement(m, noise_scale);
  if (outcome == UpdateOutcome::kRejectedByGate) {
    vision_.drop_last();  // an outlier neither starts a chord nor is held
    has_held_ = false;
    held_uses_left_ = 0;
    return outcome;
  }
  last_frame_t_ns_ = measurement.t_ns;
  has_last_frame_ = true;
  return outcome;
}

UpdateOutcome ThesisEkf::apply_measurement(const ThesisVisionMeasurement& m, double noise_scale) {
  return m.has_velocity ? apply<6>(m, noise_scale) : apply<3>(m, noise_scale);
}

template <int N>
UpdateOutcome ThesisEkf::apply(const ThesisVisionMeasurement& m, double noise_scale) {
  const ThesisMeasurementModel<N> model = thesis_measurement_model<N>(
      m, t_ns_, x_.segment<3>(0), x_.segment<3>(3), options_.filter.align_measurement_time ? &history_ : nullptr);
  const Eigen::Matrix<double, 6, 1> before = x_.segment<6>(0);
  Eigen::Matrix<double, N, kStateSize> h = Eigen::Matrix<double, N, kStateSize>::Zero();
  h.template leftCols<6>() = model.h_position_velocity;
  const KalmanUpdateResult<kStateSize> result =
      kalman_update<N, kStateSize>(x_, p_, h, model.innovation, Eigen::Matrix<double, N, N>(noise_scale * model.noise),
                                   options_.filter.gate_nis_threshold);
  last_nis_ = result.nis;
  last_nis_dof_ = N;
  if (!result.accepted) return UpdateOutcome::kRejectedByGate;
  normalize_quaternion_block<kStateSize>(x_, p_, 6);
  history_.correct(t_ns_, x_.segment<3>(0) - before.head<3>(), x_.segment<3>(3) - before.tail<3>());
  ++update_count_;
  return UpdateOutcome::kAccepted;
}

TipEstimate ThesisEkf::estimate() const {
  TipEstimate e;
  e.t_ns = t_ns_;
  e.tip_position_n = x_.segment<3>(0);
  e.tip_velocity_n = x_.segment<3>(3);
  const Vec4 q = x_.segment<4>(6).normalized();
  e.q_nb = quat_from_wxyz(q);
  e.tip_position_covariance = p_.block<3, 3>(0, 0);
  e.attitude_covariance = attitude_covariance_from_quaternion(q, p_.block<4, 4>(6, 6));
  e.valid = true;
  return e;
}

}  // namespace tiptrack::fusion
