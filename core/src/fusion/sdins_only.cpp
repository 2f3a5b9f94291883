#include "tiptrack/fusion/sdins_only.hpp"

namespace tiptrack::fusion {

SdinsOnlyFilter::SdinsOnlyFilter(const SdinsOnlyOptions& options) : options_(options) { reset(TipInitialState{}); }

void SdinsOnlyFilter::remember(const ImuIncrement& increment) {
  for (int i = nav::kMaxPreviousIntervals - 1; i > 0; --i) history_[i] = history_[i - 1];
  history_[0] = increment;
  if (history_count_ < nav::kMaxPreviousIntervals) ++history_count_;
}

void SdinsOnlyFilter::reset(const TipInitialState& initial) {
  navigator_.emplace(nav::TipNavigator::from_tip(initial.t_ns, initial.tip_position_n, initial.tip_velocity_n,
                                                 initial.q_nb, options_.lever_arm_b, initial.omega_b,
                                                 options_.strapdown));
  // The kept increments that end at or before the start, oldest first (the navigator uses up to samples − 1).
  int first = 0;
  while (first < history_count_ && history_[first].t_ns > initial.t_ns) ++first;  // any after the start
  primed_ = 0;
  for (int i = history_count_ - 1; i >= first; --i) {
    navigator_->prime(history_[i]);
    ++primed_;
  }
}

void SdinsOnlyFilter::propagate(const ImuIncrement& increment) {
  navigator_->update(increment);
  remember(increment);
}

TipEstimate SdinsOnlyFilter::estimate() const {
  TipEstimate e;
  e.t_ns = navigator_->tip().t_ns;
  e.tip_position_n = navigator_->tip().position;
  e.tip_velocity_n = navigator_->tip().velocity;
  e.q_nb = navigator_->imu_state().q_nb;
  e.valid = true;
  return e;
}

}  // namespace tiptrack::fusion
