#pragma once
// Reference estimator: the SDINS alone — core/nav's TipNavigator started at the initial state and never
// corrected (camera measurements are ignored). No covariance (NaN): it shows how fast the tip drifts.
//
// Priming. The multi-sample coning/sculling terms need the increments before the first step. The ESKF and the
// thesis filters keep the increments they were given and prime every navigator they build from them
// (Eskf::rebuild_navigator, ThesisMechanization::rebuild_navigator); this filter does the same: it keeps the
// last nav::kMaxPreviousIntervals increments, and reset() primes the new navigator with those that end at or
// before the initial time (a re-zero in the holder while the IMU streams: the increments before the re-zero
// are the history). Before the first start, prime() supplies them (the holder's increments, as
// sim::navigation_replay does); with none the first step runs without the multi-sample history (Strapdown's
// constant-rate start).
#include "tiptrack/fusion/tip_filter.hpp"
#include "tiptrack/nav/strapdown.hpp"
#include "tiptrack/nav/tip_kinematics.hpp"
#include "tiptrack/nav/tip_navigator.hpp"

#include <array>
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
  /// A fresh navigator at the initial state, primed with the kept increments that end at or before its time.
  void reset(const TipInitialState& initial) override;
  void propagate(const ImuIncrement& increment) override;
  UpdateOutcome update_tip_position(const TipPositionMeasurement&) override { return UpdateOutcome::kIgnored; }
  TipEstimate estimate() const override;
  /// An increment from before the start (oldest first), kept as history; call before reset().
  void prime(const ImuIncrement& previous) { remember(previous); }
  const nav::TipNavigator& navigator() const { return *navigator_; }
  /// Increments the current navigator was primed with.
  int primed_increments() const { return primed_; }

 private:
  void remember(const ImuIncrement& increment);

  SdinsOnlyOptions options_;
  std::optional<nav::TipNavigator> navigator_;
  std::array<ImuIncrement, nav::kMaxPreviousIntervals> history_{};  // [0] newest
  int history_count_ = 0;
  int primed_ = 0;
};

}  // namespace tiptrack::fusion
