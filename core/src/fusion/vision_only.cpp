#include "tiptrack/fusion/vision_only.hpp"

#include <stdexcept>
#include <string>

namespace tiptrack::fusion {

VisionOnlyFilter::VisionOnlyFilter(const VisionOnlyOptions& options) : options_(options) {
  if (!(options.max_baseline_s > 0.0)) {
    throw std::invalid_argument("VisionOnlyOptions.max_baseline_s must be positive (got " +
                                std::to_string(options.max_baseline_s) + ")");
  }
}

void VisionOnlyFilter::reset(const TipInitialState& initial) {
  t_ns_ = initial.t_ns;
  q_nb_ = initial.q_nb.normalized();
  fixes_ = 0;
  has_velocity_ = false;
  velocity_n_.setZero();
}

UpdateOutcome VisionOnlyFilter::update_tip_position(const TipPositionMeasurement& measurement) {
  previous_ = last_;
  last_ = measurement;
  ++fixes_;
  has_velocity_ = false;
  if (fixes_ >= 2) {
    const double baseline = ns_to_seconds(last_.t_ns - previous_.t_ns);
    if (baseline > 0.0 && baseline <= options_.max_baseline_s) {
      velocity_n_ = (last_.position_n - previous_.position_n) / baseline;
      has_velocity_ = true;
    }
  }
  return UpdateOutcome::kAccepted;
}

TipEstimate VisionOnlyFilter::estimate() const {
  TipEstimate e;
  e.t_ns = t_ns_;
  e.q_nb = q_nb_;
  if (fixes_ == 0) return e;
  e.valid = true;
  e.tip_velocity_n = has_velocity_ ? velocity_n_ : Vec3::Zero();
  e.tip_position_n = last_.position_n;
  e.tip_position_covariance = last_.covariance;
  if (options_.model == VisionOnlyModel::kConstantVelocity && has_velocity_) {
    const double age = ns_to_seconds(t_ns_ - last_.t_ns);
    const double tau = age / ns_to_seconds(last_.t_ns - previous_.t_ns);
    e.tip_position_n += velocity_n_ * age;
    e.tip_position_covariance = (1.0 + tau) * (1.0 + tau) * last_.covariance + tau * tau * previous_.covariance;
  }
  return e;
}

}  // namespace tiptrack::fusion
