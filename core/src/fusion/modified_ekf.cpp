#include "tiptrack/fusion/modified_ekf.hpp"

#include "tiptrack/fusion/thesis_ekf_update.hpp"

#include <algorithm>
#include <limits>
#include <stdexcept>
#include <string>

namespace tiptrack::fusion {

ModifiedEkf::ModifiedEkf(const ModifiedEkfOptions& options)
    : options_(options),
      mechanization_(options.filter.propagation, options.filter.lever_arm_b, options.filter.strapdown),
      last_nis_(std::numeric_limits<double>::quiet_NaN()) {
  validate_thesis_filter_options(options.filter, "ModifiedEkfOptions.filter");
  if (!(options.measurement_noise_factor > 0.0)) {
    throw std::invalid_argument("ModifiedEkfOptions.measurement_noise_factor must be positive (got " +
                                std::to_string(options.measurement_noise_factor) + ")");
  }
  if (!(options.velocity_noise_factor > 0.0)) {
    throw std::invalid_argument("ModifiedEkfOptions.velocity_noise_factor must be positive (got " +
                                std::to_string(options.velocity_noise_factor) + ")");
  }
  reset(TipInitialState{});
}

Mat34 ModifiedEkf::velocity_attitude_jacobian(const Vec4& q, const Vec3& a, double dt, const Vec3& a_previous,
                                              const Vec3& omega_previous, double previous_dt) {
  // d_v,k+1 − d_v,k = T C_k a_k − T' C_{k−1} a_{k−1} (+ (T − T') g_n) with C_{k−1} = C_k − ΔC_k,
  // ΔC_k = T' C_k Ω' (eq. 4.21, sign corrected): = C_k (T a_k − T' a_{k−1} + T'² ω' × a_{k−1}). For T = T'
  // this is T (C Δa + T C α), α = ω × a (eq. 4.20, 4.22, 4.23); ∂/∂q is linear in the vector.
  const Vec3 combined = dt * a - previous_dt * a_previous + previous_dt * previous_dt * omega_previous.cross(a_previous);
  return dcm_times_vector_jacobian(q, combined);
}

ModifiedEkf::Covariance ModifiedEkf::transition_matrix(const Vec4& q, const Vec3& a, const Vec3& omega, double dt,
                                                       const Vec3& a_previous, const Vec3& omega_previous,
                                                       double previous_dt) {
  Covariance phi = Covariance::Identity();
  phi.block<3, 3>(0, 3) = dt * Mat3::Identity();  // eq. 4.14
  phi.block<3, 4>(3, 6) = velocity_attitude_jacobian(q, a, dt, a_previous, omega_previous, previous_dt);
  phi.block<4, 4>(6, 6) += 0.5 * dt * quaternion_rate_matrix(omega);
  return phi;
}

void ModifiedEkf::reset(const TipInitialState& initial) {
  initial_ = initial;
  t_ns_ = initial.t_ns;
  const Quat q = initial.q_nb.normalized();
  position_n_ = initial.tip_position_n;
  velocity_n_ = initial.tip_velocity_n;
  x_.setZero();
  x_.segment<4>(6) = wxyz(q);
  p_.setZero();
  p_.block<4, 4>(6, 6) = quaternion_covariance_from_attitude(
      wxyz(q), initial.attitude_sigma_rad * initial.attitude_sigma_rad * Mat3::Identity());
  mechanization_.reset(initial.omega_b);
  frame_count_ = 0;
  has_previous_step_ = false;
  previous_dt_ = 0.0;
  previous_delta_position_.setZero();
  previous_delta_velocity_.setZero();
  previous_specific_force_b_.setZero();
  previous_omega_b_.setZero();
  history_.clear();
  last_nis_ = std::numeric_limits<double>::quiet_NaN();
  last_nis_dof_ = 0;
}

void ModifiedEkf::propagate(const ImuIncrement& increment) {
  const TipKinematicState start{t_ns_, position_n_, velocity_n_, quat_from_wxyz(x_.segment<4>(6))};
  const ThesisMechanizationStep& step = mechanization_.step(start, increment);
  const double h = step.dt;
  const ThesisNoise& noise = options_.filter.noise;
  Covariance qd = Covariance::Zero();
  qd.block<3, 3>(3, 3) = options_.velocity_noise_factor * noise.accel_density * noise.accel_density * h * Mat3::Identity();
  qd.block<4, 4>(6, 6) = quaternion_covariance_from_attitude(
      wxyz(step.q_start), noise.gyro_density * noise.gyro_density * h * Mat3::Identity());

  if (!has_previous_step_) {
    // The first step is eq. 4.12 itself: Δr_1 = T v_0, Δv_1 = T (C_0 a_0 + g_n) (the one place g_n enters).
    x_.segment<3>(0) = step.delta_position_n;
    x_.segment<3>(3) = step.delta_velocity_n;
    const double g = mechanization_.gravity_n().norm();
    const double sigma_v = initial_.velocity_sigma_m_s, sigma_att = initial_.attitude_sigma_rad;
    Covariance p0 = Covariance::Zero();
    p0.block<3, 3>(0, 0) = h * h * sigma_v * sigma_v * Mat3::Identity();
    p0.block<3, 3>(3, 3) = h * h * g * g * sigma_att * sigma_att * Mat3::Identity();
    p0.block<4, 4>(6, 6) = p_.block<4, 4>(6, 6);
    const Mat4 phi_q = Mat4::Identity() + 0.5 * h * quaternion_rate_matrix(step.omega_b);
    p0.block<4, 4>(6, 6) = phi_q * p0.block<4, 4>(6, 6) * phi_q.transpose();
    p_ = p0 + qd;
  } else {
    const Covariance phi = transition_matrix(wxyz(step.q_start), step.tip_specific_force_b, step.omega_b, h,
                                             previous_specific_force_b_, previous_omega_b_, previous_dt_);
    // eq. 4.14–4.15 through the mechanization's increments (header).
    x_.segment<3>(0) += step.delta_position_n - previous_delta_position_;
    x_.segment<3>(3) += step.delta_velocity_n - previous_delta_velocity_;
    p_ = phi * p_ * phi.transpose() + qd;
  }
  p_ = 0.5 * (p_ + p_.transpose());
  x_.segment<4>(6) = wxyz(step.q_end);
  position_n_ += x_.segment<3>(0);
  velocity_n_ += x_.segment<3>(3);

  has_previous_step_ = true;
  previous_dt_ = h;
  previous_delta_position_ = step.delta_position_n;
  previous_delta_velocity_ = step.delta_velocity_n;
  previous_specific_force_b_ = step.tip_specific_force_b;
  previous_omega_b_ = step.omega_b;
  t_ns_ = increment.t_ns;
  history_.push(t_ns_ - seconds_to_ns(0.5 * h), x_.segment<6>(0));
}

UpdateOutcome ModifiedEkf::update_tip_position(const TipPositionMeasurement& measurement) {
  const UpdateOutcome outcome = update_with_frame(measurement);
  if (outcome == UpdateOutcome::kRejectedByGate) {
    // An outlier does not enter later differences.
    frames_[0] = frames_[1];
    frames_[1] = frames_[2];
    --frame_count_;
  }
  return outcome;
}

UpdateOutcome ModifiedEkf::update_with_frame(const TipPositionMeasurement& measurement) {
  frames_[2] = frames_[1];
  frames_[1] = frames_[0];
  frames_[0] = measurement;
  frame_count_ = std::min(frame_count_ + 1, 3);
  const VisionVelocityOptions& vv = options_.filter.vision_velocity;
  const double baseline = ns_to_seconds(frames_[0].t_ns - frames_[1].t_ns);
  if (frame_count_ < 2 || !has_previous_step_ || !(baseline > 0.0) || baseline > vv.max_baseline_s) {
    return UpdateOutcome::kIgnored;  // no frame difference to measure the change with
  }
  const bool align = options_.filter.align_measurement_time;
  const double factor = options_.measurement_noise_factor;
  const double step = previous_dt_;  // T_i
  // Δz_r = (T_i/T_v)(r̃_l − r̃_{l−1}) at the frames' midpoint; h = Δr there (header, deviation 8).
  const double scale_r = step / baseline;
  const std::int64_t epoch_r = frames_[1].t_ns + (frames_[0].t_ns - frames_[1].t_ns) / 2;
  const std::int64_t reference = t_ns_ - seconds_to_ns(0.5 * step);  // epoch of the current Δr, Δv
  const double delta_r = align ? ns_to_seconds(reference - epoch_r) : 0.0;
  PredictionHistory::Entry past;
  Vec3 predicted_r = x_.segment<3>(0);
  if (align) {
    predicted_r = history_.value_at(epoch_r, past) ? Vec3(past.head<3>()) : Vec3(x_.segment<3>(0) - delta_r * x_.segment<3>(3));
  }
  const Vec3 innovation_r = scale_r * (frames_[0].position_n - frames_[1].position_n) - predicted_r;
  // 2S: S the frames' (mean) position covariance, scaled like the measurement.
  const Mat3 s_r = 0.5 * (frames_[0].covariance + frames_[1].covariance);
  const Mat3 noise_r = factor * scale_r * scale_r * s_r;

  const double baseline_previous = ns_to_seconds(frames_[1].t_ns - frames_[2].t_ns);
  if (vv.enabled && frame_count_ >= 3 && baseline_previous > 0.0 && baseline_previous <= vv.max_baseline_s) {
    // Δz_v = (T_i/T_v')(ṽ_l − ṽ_{l−1}), ṽ the chords (eq. 4.24), at the mean of the chords' epochs.
    const Vec3 chord = (frames_[0].position_n - frames_[1].position_n) / baseline;
    const Vec3 chord_previous = (frames_[1].position_n - frames_[2].position_n) / baseline_previous;
    const double spacing = 0.5 * (baseline + baseline_previous);
    const double scale_v = step / spacing;
    // (t_l + 2 t_{l−1} + t_{l−2}) / 4
    const std::int64_t epoch_v = frames_[2].t_ns + (frames_[0].t_ns - frames_[2].t_ns) / 4 + (frames_[1].t_ns - frames_[2].t_ns) / 2;
    Vec3 predicted_v = x_.segment<3>(3);
    if (align && history_.value_at(epoch_v, past)) predicted_v = past.tail<3>();
    const Vec3 innovation_v = scale_v * (chord - chord_previous) - predicted_v;
    // S of ṽ (thesis_ekf_vision.hpp), mean of the two chords; cross term cov(r̃_l, ṽ_l) = S_l / T_v.
    const double sigma_m = vv.model_sigma_m_s;
    const Mat3 s_v = 0.5 * ((frames_[0].covariance + frames_[1].covariance) / (baseline * baseline) +
                            (frames_[1].covariance + frames_[2].covariance) / (baseline_previous * baseline_previous)) +
                     sigma_m * sigma_m * Mat3::Identity();
    const Mat3 s_rv = frames_[0].covariance / baseline;
    Eigen::Matrix<double, 6, 1> innovation;
    innovation << innovation_r, innovation_v;
    Eigen::Matrix<double, 6, kStateSize> h = Eigen::Matrix<double, 6, kStateSize>::Zero();
    h.block<3, 3>(0, 0).setIdentity();
    h.block<3, 3>(0, 3) = -delta_r * Mat3::Identity();
    h.block<3, 3>(3, 3).setIdentity();
    Eigen::Matrix<double, 6, 6> noise;
    noise << noise_r, factor * scale_r * scale_v * s_rv, factor * scale_v * scale_r * s_rv.transpose(),
        factor * scale_v * scale_v * s_v;
    return apply<6>(innovation, h, noise);
  }
  Eigen::Matrix<double, 3, kStateSize> h = Eigen::Matrix<double, 3, kStateSize>::Zero();
  h.block<3, 3>(0, 0).setIdentity();
  h.block<3, 3>(0, 3) = -delta_r * Mat3::Identity();
  return apply<3>(innovation_r, h, noise_r);
}

template <int N>
UpdateOutcome ModifiedEkf::apply(const Eigen::Matrix<double, N, 1>& innovation,
                                 const Eigen::Matrix<double, N, kStateSize>& h, const Eigen::Matrix<double, N, N>& noise) {
  const Vec3 delta_r_before = x_.segment<3>(0), delta_v_before = x_.segment<3>(3);
  const Quat q_before = quat_from_wxyz(x_.segment<4>(6)).normalized();
  const KalmanUpdateResult<kStateSize> result =
      kalman_update<N, kStateSize>(x_, p_, h, innovation, noise, options_.filter.gate_nis_threshold);
  last_nis_ = result.nis;
  last_nis_dof_ = N;
  if (!result.accepted) return UpdateOutcome::kRejectedByGate;
  normalize_quaternion_block<kStateSize>(x_, p_, 6);
  position_n_ += x_.segment<3>(0) - delta_r_before;  // r_{k+1} = r_k + Δr⁺
  velocity_n_ += x_.segment<3>(3) - delta_v_before;
  history_.correct(t_ns_ - seconds_to_ns(0.5 * previous_dt_), x_.segment<3>(0) - delta_r_before,
                   x_.segment<3>(3) - delta_v_before);
  // Deviation 6: C_{k−1} moves with C_k.
  const Quat q_after = quat_from_wxyz(x_.segment<4>(6));
  const Mat3 rotation = (q_after * q_before.conjugate()).toRotationMatrix();
  const Vec3 gravity_part = mechanization_.gravity_n() * previous_dt_;
  previous_delta_velocity_ = rotation * (previous_delta_velocity_ - gravity_part) + gravity_part;
  return UpdateOutcome::kAccepted;
}

TipEstimate ModifiedEkf::estimate() const {
  TipEstimate e;
  e.t_ns = t_ns_;
  e.tip_position_n = position_n_;
  e.tip_velocity_n = velocity_n_;
  const Vec4 q = x_.segment<4>(6).normalized();
  e.q_nb = quat_from_wxyz(q);
  e.attitude_covariance = attitude_covariance_from_quaternion(q, p_.block<4, 4>(6, 6));
  e.valid = true;
  return e;
}

}  // namespace tiptrack::fusion
