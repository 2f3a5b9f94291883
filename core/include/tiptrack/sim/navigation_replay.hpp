#pragma once
// Run the tip navigator (core/nav) over the exact increments of a trajectory and compare it with the truth:
// the measurement behind the mechanization's acceptance tests and its benchmark. The navigator starts from the
// exact state at t = 0 with the increments before t = 0 supplied as history (prime), so that what is measured
// is the mechanization alone. Errors: |p_tip − p_tip,true| at the nominal sample epochs, and the attitude angle.
#include "tiptrack/nav/strapdown.hpp"
#include "tiptrack/sim/trajectory.hpp"

#include <string>

namespace tiptrack::sim {

struct NavigationReplayResult {
  double max_tip_error_m = 0.0;                ///< over the whole run
  double final_tip_error_m = 0.0;
  double final_attitude_error_rad = 0.0;
  double max_tip_distance_from_start_m = 0.0;  ///< of the COMPUTED tip from the TRUE tip at t = 0 (pivot tests)
  double max_tip_error_to_checkpoint_m = 0.0;  ///< over (0, checkpoint]
  double tip_error_at_checkpoint_m = 0.0;
};

/// Throws std::invalid_argument for an unknown trajectory or non-positive rate/duration.
NavigationReplayResult replay_navigation(const std::string& trajectory_name, const TrajectoryOptions& trajectory,
                                         double rate_hz, double duration_s, const nav::StrapdownOptions& options = {},
                                         double checkpoint_s = 10.0);

}  // namespace tiptrack::sim
