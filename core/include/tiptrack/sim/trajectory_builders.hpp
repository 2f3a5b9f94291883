#pragma once
// Builders of the concrete trajectories (one source file each under core/src/sim); make_trajectory() is the
// public entry point. Each builder validates the options it reads and throws std::invalid_argument.
#include "tiptrack/sim/trajectory.hpp"

namespace tiptrack::sim::detail {

std::unique_ptr<Trajectory> make_static(const TrajectoryOptions& options);
std::unique_ptr<Trajectory> make_pivot_roll(const TrajectoryOptions& options);
std::unique_ptr<Trajectory> make_pivot_pitch(const TrajectoryOptions& options);
std::unique_ptr<Trajectory> make_pivot_cone(const TrajectoryOptions& options);
std::unique_ptr<Trajectory> make_coning(const TrajectoryOptions& options);
std::unique_ptr<Trajectory> make_planar_path(const TrajectoryOptions& options);
std::unique_ptr<Trajectory> make_hand_3d(const TrajectoryOptions& options);
std::unique_ptr<Trajectory> make_turntable_positions(const TrajectoryOptions& options);
std::unique_ptr<Trajectory> make_turntable_rate(const TrajectoryOptions& options);
std::unique_ptr<Trajectory> make_turntable_steps(const TrajectoryOptions& options);

/// Throws std::invalid_argument("<field> must be positive (got x)") unless value > 0.
void require_positive(double value, const char* field);
/// Throws unless value >= 0.
void require_non_negative(double value, const char* field);

}  // namespace tiptrack::sim::detail
