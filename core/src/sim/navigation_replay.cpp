#include "tiptrack/sim/navigation_replay.hpp"

#include "tiptrack/common/rotation.hpp"
#include "tiptrack/nav/tip_navigator.hpp"
#include "tiptrack/sim/imu_synthesizer.hpp"

#include <algorithm>
#include <cmath>
#include <memory>
#include <stdexcept>

namespace tiptrack::sim {

NavigationReplayResult replay_navigation(const std::string& trajectory_name, const TrajectoryOptions& trajectory,
                                         double rate_hz, double duration_s, const nav::StrapdownOptions& options,
                                         double checkpoint_s) {
  if (!(rate_hz > 0.0) || !(duration_s > 0.0)) {
    throw std::invalid_argument("replay_navigation: rate_hz and duration_s must be positive");
  }
  const auto path = std::shared_ptr<const Trajectory>(make_trajectory(trajectory_name, trajectory));
  SynthesisConfig config;
  config.rate_hz = rate_hz;
  const ImuSynthesizer synthesizer(path, config);
  const KinematicState imu0 = synthesizer.imu_truth(0.0);
  nav::NavState initial;
  initial.position = imu0.position;
  initial.velocity = imu0.velocity;
  initial.q_nb = imu0.q_nb;
  nav::TipNavigator navigator(initial, config.tip_offset_b, imu0.omega_b, options);
  for (int k = 2 - options.samples; k <= 0; ++k) navigator.prime(synthesizer.increment(k));
  const Vec3 tip0 = synthesizer.tip_truth(0.0).position;

  NavigationReplayResult result;
  const auto steps = static_cast<std::int64_t>(std::llround(duration_s * rate_hz));
  const auto checkpoint = static_cast<std::int64_t>(std::llround(checkpoint_s * rate_hz));
  for (std::int64_t k = 1; k <= steps; ++k) {
    const nav::TipState& tip = navigator.update(synthesizer.increment(k));
    const KinematicState truth = synthesizer.tip_truth(synthesizer.sample_time(k));
    const double error = (tip.position - truth.position).norm();
    result.max_tip_error_m = std::max(result.max_tip_error_m, error);
    if (k <= checkpoint) result.max_tip_error_to_checkpoint_m = result.max_tip_error_m;
    if (k == checkpoint) result.tip_error_at_checkpoint_m = error;
    result.max_tip_distance_from_start_m = std::max(result.max_tip_distance_from_start_m, (tip.position - tip0).norm());
    if (k == steps) {
      result.final_tip_error_m = error;
      result.final_attitude_error_rad = rotation_angle_between(navigator.imu_state().q_nb, truth.q_nb);
    }
  }
  return result;
}

}  // namespace tiptrack::sim
