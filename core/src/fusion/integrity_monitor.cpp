#include "tiptrack/fusion/integrity_monitor.hpp"

#include "tiptrack/fusion/chi_square.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <limits>
#include <stdexcept>
#include <string>

namespace tiptrack::fusion {

IntegrityMonitor::IntegrityMonitor(const IntegrityOptions& options) : options_(options) {
  auto positive = [](double value, const char* field) {
    if (!(value > 0.0)) {
      throw std::invalid_argument(std::string("IntegrityOptions: ") + field + " must be positive (got " +
                                  std::to_string(value) + ")");
    }
  };
  positive(options.tip_limit_m, "tip_limit_m");
  positive(options.attitude_limit_rad, "attitude_limit_rad");
  positive(options.sigma_multiplier, "sigma_multiplier");
  if (options.anchor_fixes < 1) {
    throw std::invalid_argument("IntegrityOptions: anchor_fixes must be >= 1 (got " +
                                std::to_string(options.anchor_fixes) + ")");
  }
  if (!(options.bound_probability > 0.0 && options.bound_probability < 1.0)) {
    throw std::invalid_argument("IntegrityOptions: bound_probability must be in (0, 1) (got " +
                                std::to_string(options.bound_probability) + ")");
  }
  for (int i = 0; i <= kNuSteps; ++i) {
    chi_square_by_nu_[static_cast<std::size_t>(i)] =
        chi_square_quantile(options.bound_probability, 1.0 + 2.0 * i / kNuSteps);
  }
  if (!(options.clear_dwell_s >= 0.0) || !(options.steady_window_s >= 0.0) || !(options.steady_clear_dwell_s >= 0.0)) {
    throw std::invalid_argument("IntegrityOptions: clear_dwell_s, steady_window_s and steady_clear_dwell_s must not be "
                                "negative");
  }
  if (options.steady_raises < 0 || options.steady_raises > kMaxSteadyRaises) {
    throw std::invalid_argument("IntegrityOptions: steady_raises must be in 0.." + std::to_string(kMaxSteadyRaises) +
                                " (got " + std::to_string(options.steady_raises) + ")");
  }
  if (!(options.clear_fraction > 0.0 && options.clear_fraction <= 1.0)) {
    throw std::invalid_argument("IntegrityOptions: clear_fraction must be in (0, 1] (got " +
                                std::to_string(options.clear_fraction) + ")");
  }
}

double IntegrityMonitor::bound(const Mat3& covariance, double sigma_multiplier) {
  if (!covariance.allFinite()) return std::numeric_limits<double>::infinity();
  Eigen::SelfAdjointEigenSolver<Mat3> solver;
  solver.computeDirect(0.5 * (covariance + covariance.transpose()), Eigen::EigenvaluesOnly);
  return sigma_multiplier * std::sqrt(std::max(0.0, solver.eigenvalues().maxCoeff()));
}

double IntegrityMonitor::bound_of(const Mat3& covariance) const {
  if (!options_.norm_quantile_bound) return bound(covariance, options_.sigma_multiplier);
  if (!covariance.allFinite()) return std::numeric_limits<double>::infinity();
  Eigen::SelfAdjointEigenSolver<Mat3> solver;
  solver.computeDirect(0.5 * (covariance + covariance.transpose()), Eigen::EigenvaluesOnly);
  const Vec3 lambda = solver.eigenvalues().cwiseMax(0.0);
  const double c1 = lambda.sum();
  const double c2 = lambda.squaredNorm();
  const double c3 = lambda.array().cube().sum();
  if (!(c3 > 0.0)) return 0.0;
  const double nu = std::clamp(c2 * c2 * c2 / (c3 * c3), 1.0, 3.0);
  const double position = (nu - 1.0) / 2.0 * kNuSteps;
  const int i = std::min(kNuSteps - 1, static_cast<int>(position));
  const double w = position - i;
  const double q = (1.0 - w) * chi_square_by_nu_[static_cast<std::size_t>(i)] +
                   w * chi_square_by_nu_[static_cast<std::size_t>(i + 1)];
  return std::sqrt(std::max(0.0, c1 + std::sqrt(2.0 * c2) * (q - nu) / std::sqrt(2.0 * nu)));
}

IntegrityStatus IntegrityMonitor::update(const TipEstimate& estimate, bool vision_accepted) {
  IntegrityStatus status;
  status.tip_bound_m =
      estimate.valid ? bound_of(estimate.tip_position_covariance) : std::numeric_limits<double>::infinity();
  status.attitude_bound_rad =
      estimate.valid ? bound_of(estimate.attitude_covariance) : std::numeric_limits<double>::infinity();
  status.consistency = estimate.consistency_alarm;
  const bool exceeded = status.consistency || !(status.tip_bound_m <= options_.tip_limit_m) ||
                        !(status.attitude_bound_rad <= options_.attitude_limit_rad);
  const bool inside = !status.consistency &&
                      status.tip_bound_m <= options_.clear_fraction * options_.tip_limit_m &&
                      status.attitude_bound_rad <= options_.clear_fraction * options_.attitude_limit_rad;
  if (!inside) {
    below_ = false;
  } else if (!below_) {
    below_ = true;
    below_since_ns_ = estimate.t_ns;
  }
  if (alarm_) {
    if (vision_accepted) ++anchors_since_alarm_;
    const double dwell = steady_ ? options_.steady_clear_dwell_s : options_.clear_dwell_s;
    if (below_ && ns_to_seconds(estimate.t_ns - below_since_ns_) >= dwell - 1e-9 &&
        anchors_since_alarm_ >= options_.anchor_fixes) {
      alarm_ = false;
      steady_ = false;
      status.cleared = true;
    }
  } else if (exceeded) {
    alarm_ = true;
    anchors_since_alarm_ = 0;
    status.raised = true;
    if (options_.steady_raises > 0) {
      raise_t_ns_[static_cast<std::size_t>(next_raise_)] = estimate.t_ns;
      next_raise_ = (next_raise_ + 1) % options_.steady_raises;
      raises_ = std::min(raises_ + 1, options_.steady_raises);
      // The oldest remembered raise is the one about to be overwritten next.
      const std::int64_t oldest = raise_t_ns_[static_cast<std::size_t>(raises_ < options_.steady_raises ? 0 : next_raise_)];
      if (raises_ == options_.steady_raises && ns_to_seconds(estimate.t_ns - oldest) <= options_.steady_window_s) {
        steady_ = true;
      }
    }
  }
  status.alarm = alarm_;
  status.steady = steady_;
  return status;
}

void IntegrityMonitor::reset() {
  alarm_ = false;
  steady_ = false;
  anchors_since_alarm_ = 0;
  below_ = false;
  below_since_ns_ = 0;
  raise_t_ns_.fill(0);
  raises_ = 0;
  next_raise_ = 0;
}

}  // namespace tiptrack::fusion
