#pragma once
// Integrity monitor (thesis §1.3, "an audible or visual indication" when the tool can no longer meet its
// accuracy): raises an alarm when the filter's own 3σ bound on the tip position exceeds 1 mm or its 3σ bound
// on the attitude exceeds 1°, and clears it when vision has re-anchored the estimate.
//
// Bounds: k·√λ_max of the 3×3 tip-position covariance and of the attitude covariance (k = sigma_multiplier).
// "3σ" is read as the 3σ probability, 99.73 %, for the quantity the specification limits: the norm of the 3-D
// tip error (and of the 3-D attitude error). The norm exceeds k·σ_max with at most the χ²₃ tail
// P(χ²₃ > k²) (equality for an isotropic covariance), so k = √χ²₃(0.9973) = 3.763 (kThreeSigmaNorm). The
// per-axis k = 3 lets the norm out 2.9 % of the time: in the simulated trial (20 seeds × 20 s, hand-3d, 16
// fps) it missed 2 samples over 1 mm in each occlusion scenario where k = 3.76 missed none in one and one in
// the other (docs/fusion-eskf.md). A covariance that is not finite counts as exceeding.
// Raise: as soon as a bound exceeds its limit. Clear: when both bounds are at or below clear_fraction × limit
// AND anchor_fixes vision measurements have been accepted since the alarm was raised ("clears when vision
// re-anchors").
// A re-zero in the reference holder resets the filter (TipFilter::reset) and the monitor (reset()): the
// alarm state then follows the fresh covariance.
#include "tiptrack/fusion/tip_filter.hpp"

#include <cmath>

namespace tiptrack::fusion {

/// √χ²₃(0.9973): the radius, in σ of an isotropic 3-D Gaussian, holding 99.73 % (the 1-D 3σ probability).
inline constexpr double kThreeSigmaNorm = 3.7625;

struct IntegrityOptions {
  double tip_limit_m = 1e-3;
  double attitude_limit_rad = M_PI / 180.0;
  double sigma_multiplier = kThreeSigmaNorm;
  /// ≤ 1; below 1 adds hysteresis: once raised, the alarm holds until the bounds are below this share of
  /// the limits. 0.9: right after an outage the first fixes collapse the position covariance while velocity
  /// and attitude still carry the coast, linearised about an estimate that is millimetres off, so the bound
  /// understates the error for a fix or two (hand-3d seed 9 after a 1 s blackout: 0.98 mm true error under a
  /// 0.91 mm bound). With 0.9 the 20-seed occlusion runs miss no sample; the alarm's share of normal running
  /// goes from 3.4 % to 3.5 % (docs/fusion-eskf.md).
  double clear_fraction = 0.9;
  /// Vision measurements accepted since the alarm was raised before it may clear (≥ 1). More than one also
  /// covers the post-outage case above, but costs more availability: with 2, the alarm's share of normal
  /// running doubles (6.4 %), because a bound that hovers near the limit then waits for further fixes.
  int anchor_fixes = 1;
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
  int anchors_since_alarm_ = 0;
};

}  // namespace tiptrack::fusion
