// TipTrack's error-state EKF: propagation, history and replay, updates. Design in eskf.hpp, model in
// eskf_model.hpp.
#include "tiptrack/fusion/eskf.hpp"

#include "tiptrack/common/rotation.hpp"
#include "tiptrack/fusion/chi_square.hpp"
#include "tiptrack/fusion/eskf_covariance.hpp"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace tiptrack::fusion {

namespace {

constexpr int kIncrementRing = kEskfHistoryEpochs + nav::kMaxPreviousIntervals + 3;
constexpr int kSymmetrizeEvery = 32;

void require_non_negative(double value, const char* field) {
  if (!(value >= 0.0)) {
    throw std::invalid_argument(std::string("EskfOptions: ") + field + " must be >= 0 (got " + std::to_string(value) +
                                ")");
  }
}

void validate(const EskfOptions& o) {
  require_non_negative(o.noise.gyro_white, "noise.gyro_white");
  require_non_negative(o.noise.accel_white, "noise.accel_white");
  require_non_negative(o.noise.gyro_bias_drift, "noise.gyro_bias_drift");
  require_non_negative(o.noise.accel_bias_drift, "noise.accel_bias_drift");
  require_non_negative(o.noise.gyro_bias_correlation_time_s, "noise.gyro_bias_correlation_time_s");
  require_non_negative(o.noise.accel_bias_correlation_time_s, "noise.accel_bias_correlation_time_s");
  require_non_negative(o.noise.gyro_scale_drift, "noise.gyro_scale_drift");
  require_non_negative(o.noise.accel_scale_drift, "noise.accel_scale_drift");
  require_non_negative(o.noise.time_offset_drift, "noise.time_offset_drift");
  require_non_negative(o.noise.lever_arm_drift, "noise.lever_arm_drift");
  require_non_negative(o.initial.gyro_bias_sigma, "initial.gyro_bias_sigma");
  require_non_negative(o.initial.accel_bias_sigma, "initial.accel_bias_sigma");
  require_non_negative(o.initial.gyro_scale_sigma, "initial.gyro_scale_sigma");
  require_non_negative(o.initial.accel_scale_sigma, "initial.accel_scale_sigma");
  require_non_negative(o.initial.time_offset_sigma_s, "initial.time_offset_sigma_s");
  require_non_negative(o.initial.lever_arm_sigma_m, "initial.lever_arm_sigma_m");
  require_non_negative(o.max_extrapolation_s, "max_extrapolation_s");
  require_non_negative(o.gyro_range_rad_s, "gyro_range_rad_s");
  require_non_negative(o.accel_range_m_s2, "accel_range_m_s2");
  require_non_negative(o.saturated_rate_sigma_rad_s, "saturated_rate_sigma_rad_s");
  require_non_negative(o.saturated_force_sigma_m_s2, "saturated_force_sigma_m_s2");
  if (o.strapdown.prefilter.enabled) {
    throw std::invalid_argument("EskfOptions: strapdown.prefilter.enabled must be false (the ESKF models gravity)");
  }
  if (o.snapshot_stride < 1 || o.snapshot_stride > kEskfHistoryEpochs / 4) {
    throw std::invalid_argument("EskfOptions: snapshot_stride must be in 1.." + std::to_string(kEskfHistoryEpochs / 4) +
                                " (got " + std::to_string(o.snapshot_stride) + ")");
  }
  if (!(o.shaft_axis_b.norm() > 0.0)) throw std::invalid_argument("EskfOptions: shaft_axis_b must not be zero");
  require_non_negative(o.reinitialization.max_fix_span_s, "reinitialization.max_fix_span_s");
  require_non_negative(o.reinitialization.acceleration_allowance_m_s2, "reinitialization.acceleration_allowance_m_s2");
  require_non_negative(o.reinitialization.velocity_sigma_m_s, "reinitialization.velocity_sigma_m_s");
  require_non_negative(o.reinitialization.about_shaft_sigma_rad, "reinitialization.about_shaft_sigma_rad");
  require_non_negative(o.reinitialization.gravity_window_s, "reinitialization.gravity_window_s");
  require_non_negative(o.reinitialization.max_shaft_age_s, "reinitialization.max_shaft_age_s");
  require_non_negative(o.reinitialization.gyro_bias_sigma, "reinitialization.gyro_bias_sigma");
  require_non_negative(o.reinitialization.accel_bias_sigma, "reinitialization.accel_bias_sigma");
  require_non_negative(o.reinitialization.gyro_bias_drift, "reinitialization.gyro_bias_drift");
  require_non_negative(o.reinitialization.accel_bias_drift, "reinitialization.accel_bias_drift");
  if (!(o.gate_probability > 0.0)) {
    throw std::invalid_argument("EskfOptions: gate_probability must be > 0 (got " + std::to_string(o.gate_probability) +
                                ")");
  }
}

}  // namespace

Eskf::Eskf(const EskfOptions& options)
    : options_((validate(options), options)),
      layout_(EskfLayout::from(options.blocks)),
      noise_(options.noise),
      navigator_(nav::NavState{}, options.lever_arm_b, Vec3::Zero(), options.strapdown),
      covariance_(EskfMatrix::Zero()),
      last_nis_(std::numeric_limits<double>::quiet_NaN()),
      increments_(kIncrementRing),
      epoch_t_ns_(kIncrementRing, 0),
      consistency_(options.consistency, options.gate_probability < 1.0
                                            ? chi_square_quantile(options.gate_probability, 3)
                                            : std::numeric_limits<double>::infinity()),
      snapshots_(static_cast<std::size_t>(kEskfHistoryEpochs / options.snapshot_stride)),
      log_(kEskfMeasurementLog) {
  for (int dof = 1; dof <= 3; ++dof) {
    gate_threshold_[dof] = options_.gate_probability < 1.0 ? chi_square_quantile(options_.gate_probability, dof)
                                                          : std::numeric_limits<double>::infinity();
  }
}

void Eskf::reset(const TipInitialState& initial) {
  using namespace eskf_index;
  nominal_ = EskfNominal{};
  nominal_.lever_arm_b = options_.lever_arm_b;
  nominal_.time_offset_s = options_.time_offset_s;
  nominal_.gyro_bias = options_.gyro_bias;
  nominal_.accel_bias = options_.accel_bias;
  const Quat q = initial.q_nb.normalized();
  nominal_.imu.t_ns = initial.t_ns;
  nominal_.imu.q_nb = q;
  nominal_.imu.position = nav::imu_position_from_tip(initial.tip_position_n, q, nominal_.lever_arm_b);
  nominal_.imu.velocity = nav::imu_velocity_from_tip(initial.tip_velocity_n, q, initial.omega_b, nominal_.lever_arm_b);
  nominal_.omega_b = initial.omega_b;

  initial_ = initial;
  noise_ = options_.noise;
  layout_ = EskfLayout::from(options_.blocks);
  set_initial_covariance(initial.position_sigma_m, initial.velocity_sigma_m_s,
                         initial.attitude_sigma_rad * initial.attitude_sigma_rad * Mat3::Identity(),
                         options_.initial.gyro_bias_sigma, options_.initial.accel_bias_sigma,
                         options_.initial.gyro_scale_sigma, options_.initial.accel_scale_sigma);

  t0_ns_ = initial.t_ns;
  newest_epoch_ = 0;
  epoch_t_ns_[0] = initial.t_ns;
  log_count_ = 0;
  evicted_epoch_ = -1;
  diagnostics_ = EskfDiagnostics{};
  last_nis_ = std::numeric_limits<double>::quiet_NaN();
  last_nis_dof_ = 0;
  steps_since_symmetrize_ = 0;
  have_previous_temperature_ = false;
  last_transition_ = EskfTransition{};
  for (Snapshot& snapshot : snapshots_) snapshot.epoch = -1;
  consistency_.reset();
  consistency_alarm_ = false;
  recent_fix_count_ = 0;
  have_shaft_ = false;
  rebuild_navigator();
  store_snapshot();
  initialized_ = true;
}

void Eskf::set_initial_covariance(double position_sigma, double velocity_sigma, const Mat3& attitude_covariance,
                                  double gyro_bias_sigma, double accel_bias_sigma, double gyro_scale_sigma,
                                  double accel_scale_sigma) {
  // P in tip coordinates (δp_P, δv_P, φ, biases, …, δr independent), then to the IMU point:
  // δp_A = δp_P + [(Ĉr)×] φ − Ĉ δr,  δv_A = δv_P + [(Ĉ(ω×r))×] φ − Ĉ [ω×] δr.
  using namespace eskf_index;
  const int n = layout_.dimension;
  const Mat3 c = nominal_.imu.q_nb.toRotationMatrix();
  const Vec3& omega_b = nominal_.omega_b;
  EskfVector sigma = EskfVector::Zero();
  sigma.segment<3>(kPosition).setConstant(position_sigma);
  sigma.segment<3>(kVelocity).setConstant(velocity_sigma);
  sigma.segment<3>(kGyroBias).setConstant(gyro_bias_sigma);
  sigma.segment<3>(kAccelBias).setConstant(accel_bias_sigma);
  if (layout_.gyro_scale >= 0) sigma.segment<3>(layout_.gyro_scale).setConstant(gyro_scale_sigma);
  if (layout_.accel_scale >= 0) sigma.segment<3>(layout_.accel_scale).setConstant(accel_scale_sigma);
  if (layout_.time_offset >= 0) sigma[layout_.time_offset] = options_.initial.time_offset_sigma_s;
  if (layout_.lever_arm >= 0) sigma.segment<3>(layout_.lever_arm).setConstant(options_.initial.lever_arm_sigma_m);
  EskfMatrix to_imu = EskfMatrix::Identity();
  to_imu.block<3, 3>(kPosition, kAttitude) = skew(c * nominal_.lever_arm_b);
  to_imu.block<3, 3>(kVelocity, kAttitude) = skew(c * omega_b.cross(nominal_.lever_arm_b));
  if (layout_.lever_arm >= 0) {
    to_imu.block<3, 3>(kPosition, layout_.lever_arm) = -c;
    to_imu.block<3, 3>(kVelocity, layout_.lever_arm) = -c * skew(omega_b);
  }
  EskfMatrix tip_covariance = EskfMatrix::Zero();
  tip_covariance.diagonal() = sigma.array().square().matrix();
  tip_covariance.block<3, 3>(kAttitude, kAttitude) = attitude_covariance;
  covariance_.setZero();
  covariance_.topLeftCorner(n, n) = (to_imu * tip_covariance * to_imu.transpose()).topLeftCorner(n, n);
}

ImuIncrement Eskf::corrected(const ImuIncrement& increment) const {
  ImuIncrement out = increment;
  out.delta_theta = (increment.delta_theta - nominal_.gyro_bias * increment.dt)
                        .cwiseQuotient(Vec3::Ones() + nominal_.gyro_scale);
  out.delta_velocity = (increment.delta_velocity - nominal_.accel_bias * increment.dt)
                           .cwiseQuotient(Vec3::Ones() + nominal_.accel_scale);
  return out;
}

const ImuIncrement& Eskf::increment_at(std::int64_t epoch) const {
  return increments_[static_cast<std::size_t>(epoch % kIncrementRing)];
}

double Eskf::epoch_time_s(std::int64_t epoch) const {
  return ns_to_seconds(epoch_t_ns_[static_cast<std::size_t>(epoch % kIncrementRing)] - t0_ns_);
}

void Eskf::rebuild_navigator() {
  // ω at the epoch from the two newest corrected increments, as TipNavigator computes it.
  if (newest_epoch_ >= 2) {
    const ImuIncrement now = corrected(increment_at(newest_epoch_));
    const ImuIncrement before = corrected(increment_at(newest_epoch_ - 1));
    nominal_.omega_b = nav::rate_at_end(now.delta_theta, now.dt, before.delta_theta, before.dt);
  } else if (newest_epoch_ == 1) {
    const ImuIncrement now = corrected(increment_at(1));
    nominal_.omega_b = now.delta_theta / now.dt;
  }
  navigator_ = nav::TipNavigator(nominal_.imu, nominal_.lever_arm_b, nominal_.omega_b, options_.strapdown);
  const std::int64_t first = std::max<std::int64_t>(1, newest_epoch_ - (options_.strapdown.samples - 2));
  for (std::int64_t e = first; e <= newest_epoch_; ++e) navigator_.prime(corrected(increment_at(e)));
}

void Eskf::store_snapshot() {
  if (newest_epoch_ % options_.snapshot_stride != 0) return;
  Snapshot& snapshot =
      snapshots_[static_cast<std::size_t>((newest_epoch_ / options_.snapshot_stride) % snapshots_.size())];
  snapshot.epoch = newest_epoch_;
  snapshot.nominal = nominal_;
  copy_active_block(covariance_, snapshot.covariance, layout_.dimension);
}

void Eskf::restore_snapshot(const Snapshot& snapshot) {
  nominal_ = snapshot.nominal;
  newest_epoch_ = snapshot.epoch;
  copy_active_block(snapshot.covariance, covariance_, layout_.dimension);
  rebuild_navigator();
}

void Eskf::advance(const ImuIncrement& increment, bool count) {
  const ImuIncrement input = corrected(increment);
  const bool gyro_clipped = options_.gyro_range_rad_s > 0.0 &&
                            increment.delta_theta.cwiseAbs().maxCoeff() >= 0.995 * options_.gyro_range_rad_s * increment.dt;
  const bool accel_clipped =
      options_.accel_range_m_s2 > 0.0 &&
      increment.delta_velocity.cwiseAbs().maxCoeff() >= 0.995 * options_.accel_range_m_s2 * increment.dt;
  const Vec3 previous_tip_velocity = nominal_.tip_velocity();
  navigator_.update(input);
  const nav::StrapdownStep& step = navigator_.strapdown().last_step();
  nominal_.imu = navigator_.imu_state();
  nominal_.omega_b = navigator_.tip().omega_b;
  nominal_.tip_acceleration_n = (nominal_.tip_velocity() - previous_tip_velocity) / step.dt;
  last_transition_ = eskf_transition(step, nominal_, noise_);
  EskfProcessNoise q = eskf_process_noise(step.dt, noise_);
  if (gyro_clipped) q.attitude += std::pow(options_.saturated_rate_sigma_rad_s * step.dt, 2);
  if (accel_clipped) q.velocity += std::pow(options_.saturated_force_sigma_m_s2 * step.dt, 2);
  if (count && (gyro_clipped || accel_clipped)) ++diagnostics_.saturated_epochs;
  propagate_covariance(covariance_, last_transition_, q, layout_);
  nominal_.gyro_bias *= last_transition_.gyro_bias_decay;
  nominal_.accel_bias *= last_transition_.accel_bias_decay;
  if (++steps_since_symmetrize_ >= kSymmetrizeEvery) {
    symmetrize(covariance_, layout_.dimension);
    steps_since_symmetrize_ = 0;
  }
}

void Eskf::propagate(const ImuIncrement& increment) {
  if (!initialized_) throw std::logic_error("Eskf::propagate: call reset() first");
  if (!(increment.dt > 0.0)) {
    throw std::invalid_argument("Eskf::propagate: increment dt must be positive (got " + std::to_string(increment.dt) +
                                ")");
  }
  ImuIncrement input = increment;
  if (options_.calibration) {
    const double rate = have_previous_temperature_
                            ? (increment.temperature_c - previous_temperature_c_) / increment.dt
                            : 0.0;
    input = options_.calibration->correct(increment, rate);
    previous_temperature_c_ = increment.temperature_c;
    have_previous_temperature_ = true;
  }
  const std::int64_t epoch = newest_epoch_ + 1;
  increments_[static_cast<std::size_t>(epoch % kIncrementRing)] = input;
  epoch_t_ns_[static_cast<std::size_t>(epoch % kIncrementRing)] = increment.t_ns;
  advance(input, true);
  newest_epoch_ = epoch;
  store_snapshot();
  ++diagnostics_.propagations;
}

std::int64_t Eskf::nearest_epoch(double imu_time_s) const {
  std::int64_t best = newest_epoch_;
  double best_distance = std::abs(imu_time_s - epoch_time_s(newest_epoch_));
  const std::int64_t oldest = std::max<std::int64_t>(0, newest_epoch_ - (kIncrementRing - 1));
  for (std::int64_t e = newest_epoch_ - 1; e >= oldest; --e) {
    const double distance = std::abs(imu_time_s - epoch_time_s(e));
    if (distance >= best_distance) break;  // epochs are in time order
    best = e;
    best_distance = distance;
  }
  return best;
}

void Eskf::apply(LoggedMeasurement& m) {
  const double delta = ns_to_seconds(m.t_ns - t0_ns_) + nominal_.time_offset_s - epoch_time_s(newest_epoch_);
  auto update = [&](const auto& linear, int dof) {
    m.nis = innovation_nis(covariance_, linear, layout_.dimension);
    if (!(m.nis <= gate_threshold_[dof])) {
      m.outcome = UpdateOutcome::kRejectedByGate;
      return;
    }
    const EskfVector error = joseph_update(covariance_, linear, layout_.dimension);
    inject_error(nominal_, error, layout_);
    reset_after_injection(covariance_, error.segment<3>(eskf_index::kAttitude), layout_.dimension);
    rebuild_navigator();
    m.outcome = UpdateOutcome::kAccepted;
  };
  if (m.kind == MeasurementKind::kTipPosition) {
    update(tip_position_measurement(nominal_, layout_, m.value, m.covariance, delta), 3);
  } else {
    update(shaft_direction_measurement(nominal_, layout_, options_.shaft_axis_b, m.value, m.covariance, delta), 2);
  }
}

void Eskf::apply_logged_at(std::int64_t epoch, std::int64_t skip_index) {
  const std::int64_t first = std::max<std::int64_t>(0, log_count_ - kEskfMeasurementLog);
  for (std::int64_t i = first; i < log_count_; ++i) {
    LoggedMeasurement& m = log_[static_cast<std::size_t>(i % kEskfMeasurementLog)];
    if (m.epoch == epoch && i != skip_index) apply(m);
  }
}

UpdateOutcome Eskf::handle(const LoggedMeasurement& incoming) {
  if (!initialized_) throw std::logic_error("Eskf: call reset() before updates");
  const double t = ns_to_seconds(incoming.t_ns - t0_ns_) + nominal_.time_offset_s;
  if (t > epoch_time_s(newest_epoch_) + options_.max_extrapolation_s) {
    ++diagnostics_.future_measurements;
    return UpdateOutcome::kIgnored;
  }
  const std::int64_t epoch = nearest_epoch(t);
  // The replay starts at the snapshot at or before the epoch; it must still be in the ring, and so must every
  // logged measurement from that epoch on.
  const std::int64_t start = (epoch / options_.snapshot_stride) * options_.snapshot_stride;
  const Snapshot& snapshot =
      snapshots_[static_cast<std::size_t>((start / options_.snapshot_stride) % snapshots_.size())];
  const std::int64_t evicted = log_count_ - kEskfMeasurementLog;  // the entry the new one overwrites
  const std::int64_t lost_epoch =
      std::max(evicted_epoch_, evicted >= 0 ? log_[static_cast<std::size_t>(evicted % kEskfMeasurementLog)].epoch
                                            : std::int64_t{-1});
  const double half_step = epoch > 0 ? 0.5 * increment_at(epoch).dt : 0.0;
  if (epoch != newest_epoch_ &&
      (snapshot.epoch != start || lost_epoch >= start || t < epoch_time_s(epoch) - half_step - 1e-9)) {
    ++diagnostics_.stale_measurements;
    return UpdateOutcome::kIgnored;
  }
  evicted_epoch_ = lost_epoch;
  const std::int64_t index = log_count_++;
  LoggedMeasurement& entry = log_[static_cast<std::size_t>(index % kEskfMeasurementLog)];
  entry = incoming;
  entry.epoch = epoch;
  if (epoch == newest_epoch_) {
    apply(entry);
  } else {
    const std::int64_t final_epoch = newest_epoch_;
    restore_snapshot(snapshot);
    for (std::int64_t e = start;; ++e) {
      apply_logged_at(e, -1);
      if (e == final_epoch) break;
      advance(increment_at(e + 1), false);
      newest_epoch_ = e + 1;
      store_snapshot();
      ++diagnostics_.replayed_epochs;
    }
  }
  const LoggedMeasurement result = log_[static_cast<std::size_t>(index % kEskfMeasurementLog)];
  last_nis_ = result.nis;
  last_nis_dof_ = result.kind == MeasurementKind::kTipPosition ? 3 : 2;
  if (result.outcome == UpdateOutcome::kAccepted) ++diagnostics_.accepted;
  if (result.outcome == UpdateOutcome::kRejectedByGate) ++diagnostics_.rejected_by_gate;
  remember(result);
  if (result.kind == MeasurementKind::kTipPosition) {
    if (consistency_.add_tip_fix(result.nis, result.outcome == UpdateOutcome::kRejectedByGate)) {
      reinitialize(result);
    } else if (consistency_alarm_ && consistency_.consistent_since_reset()) {
      consistency_alarm_ = false;
    }
  }
  return result.outcome;
}

void Eskf::remember(const LoggedMeasurement& m) {
  if (m.kind == MeasurementKind::kShaftDirection) {
    if (!have_shaft_ || m.t_ns >= latest_shaft_.t_ns) latest_shaft_ = m;
    have_shaft_ = true;
    return;
  }
  RecentFix fix;
  fix.t_ns = m.t_ns;
  fix.position = m.value;
  Eigen::SelfAdjointEigenSolver<Mat3> solver;
  solver.computeDirect(0.5 * (m.covariance + m.covariance.transpose()), Eigen::EigenvaluesOnly);
  fix.variance = std::max(0.0, solver.eigenvalues().maxCoeff());
  // Keep the two latest in time ([1] newest); fixes may arrive out of order.
  if (recent_fix_count_ == 0) {
    recent_fixes_[1] = fix;
    recent_fix_count_ = 1;
  } else if (fix.t_ns >= recent_fixes_[1].t_ns) {
    recent_fixes_[0] = recent_fixes_[1];
    recent_fixes_[1] = fix;
    recent_fix_count_ = 2;
  } else if (recent_fix_count_ == 1 || fix.t_ns > recent_fixes_[0].t_ns) {
    recent_fixes_[0] = fix;
    recent_fix_count_ = 2;
  }
}

Quat Eskf::reinitialized_attitude(const LoggedMeasurement& fix, Mat3* attitude_covariance) {
  const EskfReinitialization& r = options_.reinitialization;
  const double sigma0 = initial_.attitude_sigma_rad;
  const Quat own = nominal_.imu.q_nb;  // at the fix's epoch E
  *attitude_covariance = sigma0 * sigma0 * Mat3::Identity();
  if (!have_shaft_ || std::abs(ns_to_seconds(fix.t_ns - latest_shaft_.t_ns)) > r.max_shaft_age_s) return own;
  // The shaft direction is compared with the own attitude at ITS epoch S (usually the frame set before the fix,
  // since a frame set's shaft arrives after its tip): the snapshot there, then the gyro's rotation from S to E.
  const std::int64_t shaft_epoch =
      nearest_epoch(ns_to_seconds(latest_shaft_.t_ns - t0_ns_) + nominal_.time_offset_s);
  if (shaft_epoch > newest_epoch_ || shaft_epoch < 1) return own;
  const Snapshot& snapshot = snapshots_[static_cast<std::size_t>(
      (shaft_epoch / options_.snapshot_stride) % snapshots_.size())];
  if (snapshot.epoch != shaft_epoch) return own;
  Quat s_to_e = Quat::Identity();  // body rotation from S to E
  for (std::int64_t e = shaft_epoch + 1; e <= newest_epoch_; ++e) {
    s_to_e = s_to_e * quat_from_rotvec(corrected(increment_at(e)).delta_theta);
  }
  const Quat own_at_shaft = snapshot.nominal.imu.q_nb;
  const Vec3 d = latest_shaft_.value.normalized();
  const Vec3 predicted = (own_at_shaft * options_.shaft_axis_b).normalized();
  const Vec3 axis = predicted.cross(d);
  const double angle = std::atan2(axis.norm(), predicted.dot(d));
  const double shaft_variance = 0.5 * latest_shaft_.covariance.trace();
  const double sigma_perpendicular2 = std::max(sigma0 * sigma0, shaft_variance);
  if (angle * angle <= gate_threshold_[2] * (shaft_variance + sigma0 * sigma0)) return own;

  // Rebuild at S: the tool axis onto d, then the rotation about d from gravity.
  Quat q = own_at_shaft;
  if (axis.norm() > 0.0) q = quat_from_rotvec(axis.normalized() * angle) * own_at_shaft;
  Vec3 sum_b = Vec3::Zero();
  Mat3 to_epoch = Mat3::Identity();  // body axes of epoch e → body axes of S
  double span = 0.0;
  for (std::int64_t e = shaft_epoch; e >= 1 && e > newest_epoch_ - (kIncrementRing - 2) && span < r.gravity_window_s;
       --e) {
    const ImuIncrement inc = corrected(increment_at(e));
    sum_b += to_epoch * inc.delta_velocity;
    to_epoch = to_epoch * quat_from_rotvec(-inc.delta_theta).toRotationMatrix();
    span += inc.dt;
  }
  const Mat3 across = Mat3::Identity() - d * d.transpose();
  const Vec3 up_n = -options_.strapdown.gravity_n;  // the specific force at rest
  const Vec3 measured = across * (q * sum_b);
  const Vec3 expected = across * (up_n * span);
  const double sin_limit = std::sin(17.0 * M_PI / 180.0);
  double sigma_about2 = r.about_shaft_sigma_rad * r.about_shaft_sigma_rad;
  if (span > 0.0 && measured.norm() > sin_limit * sum_b.norm() && expected.norm() > sin_limit * up_n.norm() * span) {
    const double turn = std::atan2(d.dot(measured.cross(expected)), measured.dot(expected));
    q = quat_from_rotvec(d * turn) * q;
  } else {
    sigma_about2 = std::max(sigma_about2, sigma0 * sigma0);  // the own rotation about d is kept
  }
  const Vec3 de = ((q * s_to_e).normalized() * options_.shaft_axis_b).normalized();  // the tool axis at E
  const Mat3 across_e = Mat3::Identity() - de * de.transpose();
  *attitude_covariance = sigma_perpendicular2 * across_e + sigma_about2 * de * de.transpose();
  ++diagnostics_.rebuilt_attitudes;
  return (q * s_to_e).normalized();
}

void Eskf::reinitialize(const LoggedMeasurement& fix) {
  const EskfReinitialization& r = options_.reinitialization;
  const std::int64_t final_epoch = newest_epoch_;
  // The own state at the fix's epoch E (the snapshot there is before E's updates; handle() made sure it exists).
  if (fix.epoch < newest_epoch_) {
    const std::int64_t start = (fix.epoch / options_.snapshot_stride) * options_.snapshot_stride;
    const Snapshot& snapshot =
        snapshots_[static_cast<std::size_t>((start / options_.snapshot_stride) % snapshots_.size())];
    if (snapshot.epoch == start) {
      restore_snapshot(snapshot);
      while (newest_epoch_ < fix.epoch) {
        advance(increment_at(newest_epoch_ + 1), false);
        ++newest_epoch_;
      }
    }
  }
  // Velocity from the two latest fixes.
  Vec3 tip_velocity = nominal_.tip_velocity();
  double velocity_sigma = std::max(initial_.velocity_sigma_m_s, r.velocity_sigma_m_s);
  if (recent_fix_count_ == 2) {
    const RecentFix& a = recent_fixes_[0];
    const RecentFix& b = recent_fixes_[1];
    const double span = ns_to_seconds(b.t_ns - a.t_ns);
    if (span > 0.0 && span <= r.max_fix_span_s) {
      tip_velocity = (b.position - a.position) / span;
      velocity_sigma = std::max(initial_.velocity_sigma_m_s,
                                std::sqrt(a.variance + b.variance) / span + 0.5 * r.acceleration_allowance_m_s2 * span);
    }
  }
  Mat3 attitude_covariance;
  const Quat q = reinitialized_attitude(fix, &attitude_covariance);
  const double delta = ns_to_seconds(fix.t_ns - t0_ns_) + nominal_.time_offset_s - epoch_time_s(newest_epoch_);
  const Vec3 tip_position = fix.value - tip_velocity * delta;
  nominal_.imu.q_nb = q;
  nominal_.imu.position = nav::imu_position_from_tip(tip_position, q, nominal_.lever_arm_b);
  nominal_.imu.velocity = nav::imu_velocity_from_tip(tip_velocity, q, nominal_.omega_b, nominal_.lever_arm_b);
  Eigen::SelfAdjointEigenSolver<Mat3> solver;
  solver.computeDirect(0.5 * (fix.covariance + fix.covariance.transpose()), Eigen::EigenvaluesOnly);
  const double position_sigma =
      std::max(initial_.position_sigma_m, std::sqrt(std::max(0.0, solver.eigenvalues().maxCoeff())));
  const double gyro_bias_sigma = std::max(options_.initial.gyro_bias_sigma, r.gyro_bias_sigma);
  const double accel_bias_sigma = std::max(options_.initial.accel_bias_sigma, r.accel_bias_sigma);
  double gyro_scale_sigma = options_.initial.gyro_scale_sigma, accel_scale_sigma = options_.initial.accel_scale_sigma;
  if (r.estimate_scale_factors) {
    EskfBlocks blocks = options_.blocks;
    blocks.gyro_scale = blocks.accel_scale = true;
    layout_ = EskfLayout::from(blocks);  // the history is discarded below, so no snapshot has the old layout
    if (r.gyro_scale_sigma > 0.0) gyro_scale_sigma = r.gyro_scale_sigma;
    if (r.accel_scale_sigma > 0.0) accel_scale_sigma = r.accel_scale_sigma;
  }
  set_initial_covariance(position_sigma, velocity_sigma, attitude_covariance, gyro_bias_sigma, accel_bias_sigma,
                         gyro_scale_sigma, accel_scale_sigma);
  noise_.gyro_bias_drift = std::max(noise_.gyro_bias_drift, r.gyro_bias_drift);
  noise_.accel_bias_drift = std::max(noise_.accel_bias_drift, r.accel_bias_drift);
  // The history belongs to the rejected solution: nothing before E is replayed into the new one.
  for (Snapshot& snapshot : snapshots_) snapshot.epoch = -1;
  log_count_ = 0;
  evicted_epoch_ = newest_epoch_ - 1;
  rebuild_navigator();
  store_snapshot();
  while (newest_epoch_ < final_epoch) {
    advance(increment_at(newest_epoch_ + 1), false);
    ++newest_epoch_;
    store_snapshot();
  }
  consistency_.reset();
  consistency_alarm_ = true;
  ++diagnostics_.reinitializations;
}

UpdateOutcome Eskf::update_tip_position(const TipPositionMeasurement& measurement) {
  LoggedMeasurement m;
  m.kind = MeasurementKind::kTipPosition;
  m.t_ns = measurement.t_ns;
  m.value = measurement.position_n;
  m.covariance = measurement.covariance;
  return handle(m);
}

UpdateOutcome Eskf::update_shaft_direction(const ShaftDirectionMeasurement& measurement) {
  if (!(measurement.direction_n.norm() > 0.0)) {
    throw std::invalid_argument("Eskf::update_shaft_direction: direction_n must not be zero");
  }
  LoggedMeasurement m;
  m.kind = MeasurementKind::kShaftDirection;
  m.t_ns = measurement.t_ns;
  m.value = measurement.direction_n;
  m.covariance = measurement.covariance;
  return handle(m);
}

Mat3 Eskf::tip_position_covariance() const {
  // J P Jᵀ with J = [I, 0, A, 0, 0, …, L] (A = −[(Ĉr)×], L = Ĉ; tip_position_jacobian), by blocks.
  using namespace eskf_index;
  const Mat3 a = -skew(nominal_.imu.q_nb * nominal_.lever_arm_b);
  const auto& p = covariance_;
  const Mat3 pa = p.block<3, 3>(kPosition, kAttitude) * a.transpose();
  Mat3 out = p.block<3, 3>(kPosition, kPosition) + pa + pa.transpose() +
             a * p.block<3, 3>(kAttitude, kAttitude) * a.transpose();
  if (layout_.lever_arm >= 0) {
    const int r = layout_.lever_arm;
    const Mat3 l = nominal_.imu.q_nb.toRotationMatrix();
    const Mat3 cross = (p.block<3, 3>(kPosition, r) + a * p.block<3, 3>(kAttitude, r)) * l.transpose();
    out += cross + cross.transpose() + l * p.block<3, 3>(r, r) * l.transpose();
  }
  return out;
}

Mat3 Eskf::attitude_covariance() const {
  return covariance_.block<3, 3>(eskf_index::kAttitude, eskf_index::kAttitude);
}

TipEstimate Eskf::estimate() const {
  TipEstimate e;
  if (!initialized_) return e;
  e.t_ns = nominal_.imu.t_ns;
  e.tip_position_n = nominal_.tip_position();
  e.tip_velocity_n = nominal_.tip_velocity();
  e.q_nb = nominal_.imu.q_nb;
  e.tip_position_covariance = tip_position_covariance();
  e.attitude_covariance = attitude_covariance();
  e.valid = true;
  e.consistency_alarm = consistency_alarm_;
  return e;
}

}  // namespace tiptrack::fusion
