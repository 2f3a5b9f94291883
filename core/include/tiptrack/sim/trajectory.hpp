#pragma once
// Time-continuous trajectories of the hand-held tool, with exact derivatives. A trajectory gives the TOOL TIP's
// kinematics: position/velocity/acceleration in NED nav, the attitude q_nb and ω_nb^b, ω̇_nb^b. Body axes are the
// IMU triad's: the IMU sits at the top end of the tool and body z runs along the tool axis towards the tip (thesis
// Fig. 2), so a level identity attitude is a vertical tool with its tip below the IMU.
#include "tiptrack/common/types.hpp"

#include <memory>
#include <string>
#include <vector>

namespace tiptrack::sim {

class Trajectory {
 public:
  virtual ~Trajectory() = default;
  /// Exact kinematics of the tool tip at time t (s).
  virtual KinematicState tip_state(double t) const = 0;
  /// The name the factory and the CLI use (e.g. "hand-3d").
  virtual std::string name() const = 0;
};

/// Configuration of every trajectory, SI units (angles in rad, rates in rad/s, frequencies in Hz).
/// Each trajectory reads the fields that concern it and ignores the others.
struct TrajectoryOptions {
  double duration_s = 60.0;        ///< nominal run length; turntable schedules with dwell_s <= 0 fill it
  std::uint64_t seed = 1;          ///< seed of every random draw (phases, frequencies, amplitudes)
  Vec3 origin_n = Vec3::Zero();    ///< the fixed point (pivot tip, turntable centre) or the path centre
  Vec3 initial_euler_rad = Vec3::Zero();  ///< base attitude roll, pitch, yaw (z-y-x); zero = vertical tool
  /// Tip relative to the IMU origin in body axes (lever arm r_P/A). Used by the motions defined about the
  /// IMU point (coning, turntable-*) to place the tip; give the synthesizer the same value.
  Vec3 tip_offset_b = Vec3(0.0, 0.0, 0.15);

  // pivot-roll, pivot-pitch (sinusoidal swing), pivot-cone (cone half-angle): tip fixed at origin_n.
  double pivot_amplitude_rad = 20.0 * M_PI / 180.0;
  double pivot_frequency_hz = 0.5;

  // coning: classical coning of the IMU about its own origin.
  double coning_half_angle_rad = 1.0 * M_PI / 180.0;
  double coning_frequency_hz = 10.0;

  // planar-path: figure-of-eight traced on the table plane z = origin_n.z.
  double path_extent_m = 0.15;     ///< extent along x (the y extent is 2/3 of it)
  double path_period_s = 10.0;
  double path_tilt_rad = 30.0 * M_PI / 180.0;
  double path_attitude_variation_rad = 5.0 * M_PI / 180.0;  ///< slow wobble of roll/pitch/yaw

  // hand-3d: seeded sums of sinusoids.
  double hand_position_amplitude_m = 0.10;                 ///< bound of each axis' excursion
  double hand_attitude_amplitude_rad = 30.0 * M_PI / 180.0;  ///< bound of each Euler angle's excursion
  double hand_min_frequency_hz = 0.1;
  double hand_max_frequency_hz = 2.0;
  int hand_components = 3;  ///< sinusoids per axis

  // physiological tremor (planar-path, hand-3d); set the amplitudes to 0 to switch it off.
  double tremor_position_amplitude_m = 0.2e-3;
  double tremor_attitude_amplitude_rad = 0.1 * M_PI / 180.0;
  double tremor_min_frequency_hz = 2.5;
  double tremor_max_frequency_hz = 17.0;
  int tremor_components = 3;

  // turntable-*: the IMU origin sits at the table's centre (origin_n).
  Vec3 turntable_axis_b = Vec3::UnitZ();           ///< rotation axis in body axes (normalized on use)
  double turntable_rate_rad_s = 10.0 * M_PI / 180.0;  ///< turntable-rate
  std::vector<double> turntable_step_rates_rad_s = {0.0, 10.0 * M_PI / 180, 30.0 * M_PI / 180,
                                                    60.0 * M_PI / 180, 100.0 * M_PI / 180,
                                                    -30.0 * M_PI / 180, 0.0};  ///< turntable-steps
  /// turntable-positions: orientations (roll, pitch, yaw) visited in turn, cyclically. Default: the six
  /// positions with body z, x, y each down and up.
  std::vector<Vec3> turntable_positions_euler_rad = {
      Vec3(0, 0, 0), Vec3(M_PI, 0, 0), Vec3(0, M_PI / 2, 0), Vec3(0, -M_PI / 2, 0),
      Vec3(M_PI / 2, 0, 0), Vec3(-M_PI / 2, 0, 0)};
  double turntable_dwell_s = 10.0;      ///< hold per position / rate level (<= 0: fill duration_s)
  double turntable_transition_s = 2.0;  ///< C²-smooth transition between positions / rate levels
};

/// The names accepted by make_trajectory, in a fixed order.
const std::vector<std::string>& trajectory_names();

/// Build a trajectory by name. Throws std::invalid_argument for an unknown name (listing the valid ones)
/// or for an option out of range.
std::unique_ptr<Trajectory> make_trajectory(const std::string& name, const TrajectoryOptions& options);

}  // namespace tiptrack::sim
