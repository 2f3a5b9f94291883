// Accuracy of the strapdown mechanization (tip error under hand motion, coning, pivoting about the tip), on
// exact synthesized increments (core/sim, no sensor errors), starting from the exact truth state at t = 0 (the
// history of increments before t = 0 supplied through prime()). Figures measured with this build (Release,
// x86-64) are quoted in each test; docs/benchmarks.md repeats them.
#include "tiptrack/sim/navigation_replay.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace tiptrack::nav {
namespace {

using sim::replay_navigation;

// Hand motion. hand-3d (seed 1, default options: ±10 cm, ±30°, 0.1–2 Hz, tremor 0.2 mm / 0.1° at 2.5–17 Hz).
// Measured, default options (6-sample coning/sculling): 100 Hz: max tip error over [0, 10 s] 0.0357 mm,
// 0.0321 mm at 10 s, 1.32 mm at 60 s; 200 Hz: 0.0054 mm at 10 s (ratio 5.9), 0.091 mm at 60 s (ratio
// 14.5). The thesis' two-sample form (samples = 2) gives 1.25 mm at 10 s and 41 mm at 60 s at 100 Hz.
TEST(NavAcceptance, HandMotionTipErrorBelowATenthOfAMillimetreAfterTenSeconds) {
  const sim::TrajectoryOptions trajectory;
  const sim::NavigationReplayResult at100 = replay_navigation("hand-3d", trajectory, 100.0, 10.0);
  const sim::NavigationReplayResult at200 = replay_navigation("hand-3d", trajectory, 200.0, 10.0);
  EXPECT_LT(at100.max_tip_error_m, 0.1e-3);
  EXPECT_GE(at100.final_tip_error_m / at200.final_tip_error_m, 3.5);
}

TEST(NavAcceptance, HandMotionSixtySecondFigure) {
  // The 60 s figure of the hand-motion case (reported, bounded loosely: 1.32 mm measured; a broken sculling or
  // coning term gives tens of mm).
  const sim::NavigationReplayResult at100 = replay_navigation("hand-3d", sim::TrajectoryOptions{}, 100.0, 60.0);
  EXPECT_LT(at100.final_tip_error_m, 2.0e-3);
}

// Coning. Classical coning, half-angle 1°, 10 Hz, sampled at 100 Hz, 60 s. Attitude drift = angle between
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
  const double drift_off = replay_navigation("coning", trajectory, 100.0, 60.0, uncompensated).final_attitude_error_rad;
  const double drift_two = replay_navigation("coning", trajectory, 100.0, 60.0, two_sample).final_attitude_error_rad;
  const double drift_on = replay_navigation("coning", trajectory, 100.0, 60.0).final_attitude_error_rad;
  EXPECT_GE(drift_off / drift_two, 10.0);
  EXPECT_GE(drift_off / drift_on, 10.0);
}

// Pivoting. Pure pivoting about the tip (thesis Figs. 3–6: roll, pitch, cone; ±20° at 0.5 Hz), perfect IMU,
// 10 s at 100 Hz: the tip from eq. 2.23 in its exact interval-integral form (TipNavigator) stays at the
// pivot. Measured max distance from the pivot: roll 1.69e-3 mm, pitch 1.69e-3 mm, cone 6.26e-3 mm (the
// thesis' two-sample form: 1.70e-3, 1.70e-3 and 1.93e-2 mm — it fails the cone).
TEST(NavAcceptance, PivotingTipStaysWithinHundredthOfAMillimetre) {
  for (const char* name : {"pivot-roll", "pivot-pitch", "pivot-cone"}) {
    const sim::NavigationReplayResult result = replay_navigation(name, sim::TrajectoryOptions{}, 100.0, 10.0);
    EXPECT_LT(result.max_tip_distance_from_start_m, 0.01e-3) << name;
  }
}

}  // namespace
}  // namespace tiptrack::nav
