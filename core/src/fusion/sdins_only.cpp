#include "tiptrack/fusion/sdins_only.hpp"

namespace tiptrack::fusion {

SdinsOnlyFilter::SdinsOnlyFilter(const SdinsOnlyOptions& options) : options_(options) { reset(TipInitialState{}); }

void SdinsOnlyFilter::reset(const TipInitialState& initial) {
  navigator_.emplace(nav::TipNavigator::from_tip(initial.t_ns, initial.tip_position_n, initial.tip_velocity_n,
                                                 initial.q_nb, options_.lever_arm_b, initial.omega_b,
                                                 options_.strapdown));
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
