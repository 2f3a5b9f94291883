#include "tiptrack/fusion/integrity_monitor.hpp"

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

IntegrityStatus IntegrityMonitor::update(const TipEstimate& estimate, bool vision_accepted) {
  IntegrityStatus status;
  status.tip_bound_m = estimate.valid ? bound(estimate.tip_position_covariance, options_.sigma_multiplier)
                                      : std::numeric_limits<double>::infinity();
  status.attitude_bound_rad = estimate.valid ? bound(estimate.attitude_covariance, options_.sigma_multiplier)
                                             : std::numeric_limits<double>::infinity();
  const bool exceeded = !(status.tip_bound_m <= options_.tip_limit_m) ||
                        !(status.attitude_bound_rad <= options_.attitude_limit_rad);
  if (alarm_) {
    if (vision_accepted) ++anchors_since_alarm_;
    const bool inside = status.tip_bound_m <= options_.clear_fraction * options_.tip_limit_m &&
                        status.attitude_bound_rad <= options_.clear_fraction * options_.attitude_limit_rad;
    if (inside && anchors_since_alarm_ >= options_.anchor_fixes) {
      alarm_ = false;
      status.cleared = true;
    }
  } else if (exceeded) {
    alarm_ = true;
    anchors_since_alarm_ = 0;
    status.raised = true;
  }
  status.alarm = alarm_;
  return status;
}

void IntegrityMonitor::reset() {
  alarm_ = false;
  anchors_since_alarm_ = 0;
}

}  // namespace tiptrack::fusion
