#pragma once
// Reference estimator: vision alone. The output is the latest triangulated tip, at the IMU rate (the
// increments only advance the clock), with one of two documented models between frames:
//   kHold            — the last fix, unchanged until the next one (zero-order hold);
//   kConstantVelocity — the last fix moved on with the chord velocity of the last two fixes (eq. 4.4),
//                      r(t) = r̃_l + ṽ_l (t − t_l), when the two fixes are at most max_baseline_s apart.
// Before the first fix the estimate is invalid. The tip velocity is the chord velocity (zero before the
// second fix). One marker carries no attitude: q_nb stays the initial attitude and its covariance is NaN.
// The position covariance is that of the fix (kHold) or of the extrapolation from the last two fixes
// ((1 + τ)² S_l + τ² S_{l−1}, τ = (t − t_l)/Δt); it ignores the motion since the fix.
#include "tiptrack/fusion/tip_filter.hpp"

namespace tiptrack::fusion {

enum class VisionOnlyModel { kHold, kConstantVelocity };

struct VisionOnlyOptions {
  VisionOnlyModel model = VisionOnlyModel::kHold;
  double max_baseline_s = 0.5;  ///< no chord velocity across a longer gap
};

class VisionOnlyFilter final : public TipFilter {
 public:
  /// Throws std::invalid_argument for a non-positive max_baseline_s.
  explicit VisionOnlyFilter(const VisionOnlyOptions& options = {});
  const char* name() const override { return "vision-only"; }
  void reset(const TipInitialState& initial) override;
  void propagate(const ImuIncrement& increment) override { t_ns_ = increment.t_ns; }
  UpdateOutcome update_tip_position(const TipPositionMeasurement& measurement) override;
  TipEstimate estimate() const override;

 private:
  VisionOnlyOptions options_;
  std::int64_t t_ns_ = 0;
  Quat q_nb_ = Quat::Identity();
  int fixes_ = 0;
  TipPositionMeasurement last_, previous_;
  bool has_velocity_ = false;
  Vec3 velocity_n_ = Vec3::Zero();
};

}  // namespace tiptrack::fusion
