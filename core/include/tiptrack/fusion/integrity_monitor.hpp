#pragma once
// Integrity monitor (thesis §1.3, "an audible or visual indication" when the tool can no longer meet its
// accuracy): raises an alarm when the filter's own 3σ bound on the tip position exceeds 1 mm or its 3σ bound
// on the attitude exceeds 1°, and clears it when vision has re-anchored the estimate.
//
// Bounds: k·√λ_max of the 3×3 tip-position covariance and of the attitude covariance (k = sigma_multiplier,
// 3 by default): the worst direction, so that each axis' error stays inside the bound with 99.7 %. (The norm
// of a 3-D error exceeds k·σ_max with at most the χ²₃ tail, 2.9 % at k = 3 for an isotropic error; set k = 3.76
// for a 99.7 % bound on the norm.) A covariance that is not finite counts as exceeding.
// Raise: as soon as a bound exceeds its limit. Clear: when both bounds are at or below clear_fraction × limit
// AND a vision measurement has been accepted since the alarm was raised ("clears when vision re-anchors").
// A re-zero in the reference holder resets the filter (TipFilter::reset) and the monitor (reset()): the
// alarm state then follows the fresh covariance.
#include "tiptrack/fusion/tip_filter.hpp"

#include <cmath>

namespace tiptrack::fusion {

struct IntegrityOptions {
  double tip_limit_m = 1e-3;
  double attitude_limit_rad = M_PI / 180.0;
  double sigma_multiplier = 3.0;
  double clear_fraction = 1.0;  ///< ≤ 1; below 1 adds hysteresis
};

struct IntegrityStatus {
  bool alarm = false;
  bool raised = false;   ///< raised at this call
  bool cleared = false;  ///< cleared at this call
  double tip_bound_m = 0.0;
  double attitude_bound_rad = 0.0;
};

class IntegrityMonitor {
 public:
  /// Throws std::invalid_argument for non-positive limits or multiplier, or clear_fraction outside (0, 1].
  explicit IntegrityMonitor(const IntegrityOptions& options = {});

  /// Evaluate one estimate; vision_accepted: a vision measurement was accepted since the previous call.
  IntegrityStatus update(const TipEstimate& estimate, bool vision_accepted);
  void reset();
  bool alarm() const { return alarm_; }
  const IntegrityOptions& options() const { return options_; }

  /// k·√λ_max of a 3×3 covariance (+∞ if it has a non-finite entry).
  static double bound(const Mat3& covariance, double sigma_multiplier);

 private:
  IntegrityOptions options_;
  bool alarm_ = false;
  bool anchored_since_alarm_ = false;
};

}  // namespace tiptrack::fusion
