// Posterior Cramér–Rao bound along the true trajectory; see pcrb.hpp.
#include "tiptrack/fusion/pcrb.hpp"

#include "tiptrack/fusion/eskf.hpp"
#include "tiptrack/fusion/eskf_covariance.hpp"
#include "tiptrack/fusion/eskf_model.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace tiptrack::fusion {

namespace {

/// The ESKF nominal state at the truth (scale, bias, offset errors all zero relative to it).
EskfNominal nominal_at(const KinematicState& imu, const EskfOptions& options) {
  EskfNominal nominal;
  nominal.imu.t_ns = 0;
  nominal.imu.position = imu.position;
  nominal.imu.velocity = imu.velocity;
  nominal.imu.q_nb = imu.q_nb;
  nominal.omega_b = imu.omega_b;
  nominal.lever_arm_b = options.lever_arm_b;
  nominal.time_offset_s = options.time_offset_s;
  const Vec3& r = options.lever_arm_b;
  nominal.tip_acceleration_n =
      imu.acceleration + imu.q_nb * (imu.omega_dot_b.cross(r) + imu.omega_b.cross(imu.omega_b.cross(r)));
  return nominal;
}

}  // namespace

PcrbResult posterior_cramer_rao_bound(const EskfOptions& options, const TipInitialState& initial,
                                      const PcrbTruth& truth, const std::vector<TipPositionMeasurement>& tips,
                                      const std::vector<ShaftDirectionMeasurement>& shafts,
                                      const PcrbDelivery& delivery) {
  if (truth.imu.size() != truth.increments.size() + 1) {
    throw std::invalid_argument("posterior_cramer_rao_bound: truth.imu must have increments.size() + 1 = " +
                                std::to_string(truth.increments.size() + 1) + " states (got " +
                                std::to_string(truth.imu.size()) + ")");
  }
  auto check_delivery = [](const std::vector<std::int64_t>& epochs, std::size_t measurements, const char* kind) {
    if (epochs.empty() || epochs.size() == measurements) return;
    throw std::invalid_argument(std::string("posterior_cramer_rao_bound: delivery.") + kind + "_epoch has " +
                                std::to_string(epochs.size()) + " entries for " + std::to_string(measurements) +
                                " " + kind + " measurements");
  };
  check_delivery(delivery.tip_epoch, tips.size(), "tip");
  check_delivery(delivery.shaft_epoch, shafts.size(), "shaft");
  // Initial covariance exactly as the filter's (an Eskf reset at the truth).
  Eskf start(options);
  TipInitialState at_truth = initial;
  const KinematicState& imu0 = truth.imu[0];
  at_truth.q_nb = imu0.q_nb;
  at_truth.omega_b = imu0.omega_b;
  at_truth.tip_position_n = imu0.position + imu0.q_nb * options.lever_arm_b;
  at_truth.tip_velocity_n = imu0.velocity + imu0.q_nb * imu0.omega_b.cross(options.lever_arm_b);
  start.reset(at_truth);
  const EskfLayout layout = start.layout();
  EskfMatrix bound = start.covariance();

  // Epoch times and the measurements' nearest epochs.
  const std::size_t epochs = truth.imu.size();
  std::vector<double> t(epochs);
  t[0] = ns_to_seconds(initial.t_ns);
  for (std::size_t k = 1; k < epochs; ++k) t[k] = ns_to_seconds(truth.increments[k - 1].t_ns);
  auto nearest = [&](std::int64_t t_ns, double* delta) {
    const double when = ns_to_seconds(t_ns) + options.time_offset_s;
    const auto it = std::lower_bound(t.begin(), t.end(), when);
    std::size_t k = static_cast<std::size_t>(it - t.begin());
    if (k == epochs || (k > 0 && when - t[k - 1] <= t[k] - when)) k = k == 0 ? 0 : k - 1;
    *delta = when - t[k];
    return k;
  };
  std::vector<std::vector<std::size_t>> tips_at(epochs), shafts_at(epochs);
  std::vector<std::vector<double>> tip_delta(epochs), shaft_delta(epochs);
  // The latest delivery epoch of the measurements exposed at each epoch (−1: none exposed there).
  std::vector<std::int64_t> delivered_at(epochs, -1);
  auto note_delivery = [&](std::size_t k, const std::vector<std::int64_t>& when, std::size_t i) {
    const std::int64_t d = when.empty() ? static_cast<std::int64_t>(k) : std::max<std::int64_t>(when[i], k);
    delivered_at[k] = std::max(delivered_at[k], d);
  };
  for (std::size_t i = 0; i < tips.size(); ++i) {
    double delta = 0.0;
    const std::size_t k = nearest(tips[i].t_ns, &delta);
    tips_at[k].push_back(i);
    tip_delta[k].push_back(delta);
    note_delivery(k, delivery.tip_epoch, i);
  }
  for (std::size_t i = 0; i < shafts.size(); ++i) {
    double delta = 0.0;
    const std::size_t k = nearest(shafts[i].t_ns, &delta);
    shafts_at[k].push_back(i);
    shaft_delta[k].push_back(delta);
    note_delivery(k, delivery.shaft_epoch, i);
  }
  // Branches of the bound without the pending measurements (see pcrb.hpp), oldest first.
  struct PendingBranch {
    std::int64_t delivered_at;
    EskfMatrix bound;
  };
  std::vector<PendingBranch> pending;
  pending.reserve(8);

  PcrbResult result;
  result.t_ns.reserve(epochs);
  result.tip_position.reserve(epochs);
  result.attitude.reserve(epochs);
  for (std::size_t k = 0; k < epochs; ++k) {
    const EskfNominal at = nominal_at(truth.imu[k], options);
    if (k > 0) {
      const ImuIncrement& increment = truth.increments[k - 1];
      nav::StrapdownStep step;
      step.dt = increment.dt;
      step.delta_theta = increment.delta_theta;
      step.delta_velocity = increment.delta_velocity;
      step.c_previous = truth.imu[k - 1].q_nb.toRotationMatrix();
      step.c_current = truth.imu[k].q_nb.toRotationMatrix();
      const auto transition = eskf_transition(step, at, options.noise);
      const auto process_noise = eskf_process_noise(increment.dt, options.noise);
      propagate_covariance(bound, transition, process_noise, layout);
      for (PendingBranch& branch : pending) propagate_covariance(branch.bound, transition, process_noise, layout);
    }
    const auto epoch = static_cast<std::int64_t>(k);
    pending.erase(std::remove_if(pending.begin(), pending.end(),
                                 [epoch](const PendingBranch& b) { return b.delivered_at <= epoch; }),
                  pending.end());
    if (delivered_at[k] > epoch) pending.push_back({delivered_at[k], bound});
    for (std::size_t j = 0; j < tips_at[k].size(); ++j) {
      const TipPositionMeasurement& m = tips[tips_at[k][j]];
      auto linear = tip_position_measurement(at, layout, Vec3::Zero(), m.covariance, tip_delta[k][j]);
      joseph_update(bound, linear, layout.dimension);
    }
    for (std::size_t j = 0; j < shafts_at[k].size(); ++j) {
      const ShaftDirectionMeasurement& m = shafts[shafts_at[k][j]];
      auto linear = shaft_direction_measurement(at, layout, options.shaft_axis_b, m.direction_n, m.covariance,
                                                shaft_delta[k][j]);
      joseph_update(bound, linear, layout.dimension);
    }
    const Eigen::Matrix<double, 3, kEskfMaxStates> j = tip_position_jacobian(at, layout);
    const EskfMatrix& reported = pending.empty() ? bound : pending.front().bound;
    result.t_ns.push_back(k == 0 ? initial.t_ns : truth.increments[k - 1].t_ns);
    result.tip_position.push_back(j * reported * j.transpose());
    result.attitude.push_back(reported.block<3, 3>(eskf_index::kAttitude, eskf_index::kAttitude));
  }
  return result;
}

double pcrb_efficiency(double achieved_tip_rms_m, const std::vector<Mat3>& tip_bounds, std::size_t first) {
  if (first >= tip_bounds.size()) return std::numeric_limits<double>::quiet_NaN();
  double sum = 0.0;
  for (std::size_t k = first; k < tip_bounds.size(); ++k) sum += tip_bounds[k].trace();
  return achieved_tip_rms_m / std::sqrt(sum / static_cast<double>(tip_bounds.size() - first));
}

}  // namespace tiptrack::fusion
