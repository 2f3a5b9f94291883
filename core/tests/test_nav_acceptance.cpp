// Issue 2 acceptance items 2, 3 and 4 for the strapdown mechanization, on exact synthesized increments
// (core/sim, no sensor errors), starting from the exact truth state at t = 0 (the history of increments
// before t = 0 supplied through prime()). Figures measured with this build (Release, x86-64) are quoted in
// each test; docs/benchmarks.md repeats them.
#include "tiptrack/common/rotation.hpp"
#include "tiptrack/nav/tip_navigator.hpp"
#include "tiptrack/sim/imu_synthesizer.hpp"
#include "tiptrack/sim/trajectory.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>

namespace tiptrack::nav {
namespace {

struct RunResult {
  double max_tip_error_m = 0.0;       ///< max over the run of |p_tip − p_tip,true|
  double final_tip_error_m = 0.0;
  double final_attitude_error_rad = 0.0;
  double max_tip_distance_from_start_m = 0.0;  ///< of the COMPUTED tip from the TRUE tip at t = 0
};

RunResult run_navigator(const std::string& trajectory_name, const sim::TrajectoryOptions& trajectory_options,
                        double rate_hz, double duration_s, const StrapdownOptions& options = {}) {
  const auto trajectory =
      std::shared_ptr<const sim::Trajectory>(sim::make_trajectory(trajectory_name, trajectory_options));
  sim::SynthesisConfig config;
  config.rate_hz = rate_hz;
  const sim::ImuSynthesizer synthesizer(trajectory, config);
  const KinematicState imu0 = synthesizer.imu_truth(0.0);
  NavState initial;
  initial.position = imu0.position;
  initial.velocity = imu0.velocity;
  initial.q_nb = imu0.q_nb;
  TipNavigator navigator(initial, config.tip_offset_b, imu0.omega_b, options);
  for (int k = 2 - options.samples; k <= 0; ++k) navigator.prime(synthesizer.increment(k));
  const Vec3 tip0 = synthesizer.tip_truth(0.0).position;
  RunResult result;
  const auto steps = static_cast<std::int64_t>(std::llround(duration_s * rate_hz));
  for (std::int64_t k = 1; k <= steps; ++k) {
    const TipState& tip = navigator.update(synthesizer.increment(k));
    const KinematicState truth = synthesizer.tip_truth(synthesizer.sample_time(k));
    const double error = (tip.position - truth.position).norm();
    result.max_tip_error_m = std::max(result.max_tip_error_m, error);
    result.max_tip_distance_from_start_m =
        std::max(result.max_tip_distance_from_start_m, (tip.position - tip0).norm());
    if (k == steps) {
      result.final_tip_error_m = error;
      result.final_attitude_error_rad = rotation_angle_between(navigator.imu_state().q_nb, truth.q_nb);
    }
  }
  return result;
}

// Item 2. hand-3d (seed 1, default options: ±10 cm, ±30°, 0.1–2 Hz, tremor 0.2 mm / 0.1° at 2.5–17 Hz).
// Measured, default options (6-sample coning/sculling): 100 Hz: max tip error over [0, 10 s] 0.0357 mm,
// 0.0321 mm at 10 s, 1.32 mm at 60 s; 200 Hz: 0.0054 mm at 10 s (ratio 5.9), 0.091 mm at 60 s (ratio
// 14.5). The thesis' two-sample form (samples = 2) gives 1.25 mm at 10 s and 41 mm at 60 s at 100 Hz.
TEST(NavAcceptance, HandMotionTipErrorBelowATenthOfAMillimetreAfterTenSeconds) {
  const sim::TrajectoryOptions trajectory;
  const RunResult at100 = run_navigator("hand-3d", trajectory, 100.0, 10.0);
  const RunResult at200 = run_navigator("hand-3d", trajectory, 200.0, 10.0);
  EXPECT_LT(at100.max_tip_error_m, 0.1e-3);
  EXPECT_GE(at100.final_tip_error_m / at200.final_tip_error_m, 3.5);
}

TEST(NavAcceptance, HandMotionSixtySecondFigure) {
  // The 60 s figure of item 2 (reported, bounded loosely: 1.32 mm measured; a broken sculling or coning
  // term gives tens of mm).
  const RunResult at100 = run_navigator("hand-3d", sim::TrajectoryOptions{}, 100.0, 60.0);
  EXPECT_LT(at100.final_tip_error_m, 2.0e-3);
}

// Item 3. Classical coning, half-angle 1°, 10 Hz, sampled at 100 Hz, 60 s. Attitude drift = angle between
// computed and true attitude at 60 s. Measured: uncompensated 3.70e-2 rad; thesis two-sample 2.85e-3 rad
// (13×, λ = Ωh = 0.63 leaves 8 % of the coning); default six-sample 3.30e-5 rad (1124×).
TEST(NavAcceptance, ConingCompensationCutsAttitudeDriftTenfold) {
  sim::TrajectoryOptions trajectory;
  trajectory.coning_half_angle_rad = 1.0 * M_PI / 180.0;
  trajectory.coning_frequency_hz = 10.0;
  StrapdownOptions uncompensated;
  uncompensated.coning_compensation = false;
  StrapdownOptions two_sample;
  two_sample.samples = 2;
  const double drift_off = run_navigator("coning", trajectory, 100.0, 60.0, uncompensated).final_attitude_error_rad;
  const double drift_two = run_navigator("coning", trajectory, 100.0, 60.0, two_sample).final_attitude_error_rad;
  const double drift_on = run_navigator("coning", trajectory, 100.0, 60.0).final_attitude_error_rad;
  EXPECT_GE(drift_off / drift_two, 10.0);
  EXPECT_GE(drift_off / drift_on, 10.0);
}

// Item 4. Pure pivoting about the tip (thesis Figs. 3–6: roll, pitch, cone; ±20° at 0.5 Hz), perfect IMU,
// 10 s at 100 Hz: the tip from eq. 2.23 in its exact interval-integral form (TipNavigator) stays at the
// pivot. Measured max distance from the pivot: roll 1.69e-3 mm, pitch 1.69e-3 mm, cone 6.26e-3 mm (the
// thesis' two-sample form: 1.70e-3, 1.70e-3 and 1.93e-2 mm — it fails the cone).
TEST(NavAcceptance, PivotingTipStaysWithinHundredthOfAMillimetre) {
  for (const char* name : {"pivot-roll", "pivot-pitch", "pivot-cone"}) {
    const RunResult result = run_navigator(name, sim::TrajectoryOptions{}, 100.0, 10.0);
    EXPECT_LT(result.max_tip_distance_from_start_m, 0.01e-3) << name;
  }
}

}  // namespace
}  // namespace tiptrack::nav
