#pragma once
// Reference estimator: the SDINS alone — core/nav's TipNavigator started at the initial state and never
// corrected (camera measurements are ignored). No covariance (NaN): it shows how fast the tip drifts.
// The interface gives no increments before the start, so the first step runs without the multi-sample
// history (Strapdown's constant-rate start), as a tool lifted from its holder would.
#include "tiptrack/fusion/tip_filter.hpp"
#include "tiptrack/nav/strapdown.hpp"
#include "tiptrack/nav/tip_kinematics.hpp"
#include "tiptrack/nav/tip_navigator.hpp"

#include <optional>

namespace tiptrack::fusion {

struct SdinsOnlyOptions {
  Vec3 lever_arm_b = nav::default_lever_arm();
  nav::StrapdownOptions strapdown;
};

class SdinsOnlyFilter final : public TipFilter {
 public:
  explicit SdinsOnlyFilter(const SdinsOnlyOptions& options = {});
  const char* name() const override { return "sdins-only"; }
  void reset(const TipInitialState& initial) override;
  void propagate(const ImuIncrement& increment) override { navigator_->update(increment); }
  UpdateOutcome update_tip_position(const TipPositionMeasurement&) override { return UpdateOutcome::kIgnored; }
  TipEstimate estimate() const override;
  const nav::TipNavigator& navigator() const { return *navigator_; }

 private:
  SdinsOnlyOptions options_;
  std::optional<nav::TipNavigator> navigator_;
};

}  // namespace tiptrack::fusion
