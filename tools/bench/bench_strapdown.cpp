// Strapdown mechanization benchmark (throughput) and its accuracy figures (hand motion, coning, pivoting about
// the tip).
//   build/<dir>/tools/bench/bench_strapdown [--quick]
// Throughput: one core, increments pre-synthesized (hand-3d, 100 Hz) so that only the mechanization is
// timed; reported as IMU samples per second, best of 5 repetitions. Accuracy: exact increments from core/sim,
// exact initial state, as in core/tests/test_nav_acceptance.cpp.
#include "tiptrack/common/rotation.hpp"
#include "tiptrack/nav/tip_navigator.hpp"
#include "tiptrack/sim/imu_synthesizer.hpp"
#include "tiptrack/sim/navigation_replay.hpp"
#include "tiptrack/sim/trajectory.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

using namespace tiptrack;
using namespace tiptrack::nav;

namespace {

double throughput(const std::vector<ImuIncrement>& increments, const StrapdownOptions& options, bool tip,
                  std::int64_t total_samples) {
  double best = 0.0;
  for (int repetition = 0; repetition < 5; ++repetition) {
    Strapdown strapdown(NavState{}, options);
    TipNavigator navigator(NavState{}, default_lever_arm(), Vec3::Zero(), options);
    const auto start = std::chrono::steady_clock::now();
    double sink = 0.0;
    for (std::int64_t n = 0; n < total_samples;) {
      for (const ImuIncrement& increment : increments) {
        if (tip) {
          sink += navigator.update(increment).position.x();
        } else {
          sink += strapdown.update(increment).position.x();
        }
        if (++n == total_samples) break;
      }
    }
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (sink == 12345.678) std::printf(" ");  // keep the work observable
    best = std::max(best, static_cast<double>(total_samples) / seconds);
  }
  return best;
}

}  // namespace

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::strcmp(argv[1], "--quick") == 0;
  StrapdownOptions six;  // default: 6 samples
  StrapdownOptions two;
  two.samples = 2;

  // --- throughput ---
  sim::TrajectoryOptions hand;
  const auto trajectory = std::shared_ptr<const sim::Trajectory>(sim::make_trajectory("hand-3d", hand));
  sim::SynthesisConfig config;
  const sim::ImuSynthesizer synthesizer(trajectory, config);
  std::vector<ImuIncrement> increments;
  increments.reserve(20000);
  for (std::int64_t k = 1; k <= 20000; ++k) increments.push_back(synthesizer.increment(k));
  const std::int64_t samples = quick ? 2'000'000 : 10'000'000;
  std::printf("Strapdown throughput (one core, %lld samples, best of 5):\n", static_cast<long long>(samples));
  std::printf("  Strapdown, 6-sample (default)  %8.2f M samples/s\n", throughput(increments, six, false, samples) / 1e6);
  std::printf("  Strapdown, 2-sample (thesis)   %8.2f M samples/s\n", throughput(increments, two, false, samples) / 1e6);
  std::printf("  TipNavigator, 6-sample         %8.2f M samples/s\n", throughput(increments, six, true, samples) / 1e6);

  // --- accuracy ---
  std::printf("\nHand motion, hand-3d, exact increments and initial state (tip error, mm):\n");
  for (const auto& [label, options] : {std::pair<const char*, StrapdownOptions>{"6-sample", six}, {"2-sample", two}}) {
    const sim::NavigationReplayResult r100 = sim::replay_navigation("hand-3d", hand, 100.0, 60.0, options);
    const sim::NavigationReplayResult r200 = sim::replay_navigation("hand-3d", hand, 200.0, 60.0, options);
    std::printf("  %s: 100 Hz max[0,10s] %.4f, at 10 s %.4f, at 60 s %.4f | 200 Hz at 10 s %.4f, at 60 s %.4f | "
                "ratio 10 s %.1f, 60 s %.1f\n",
                label, 1e3 * r100.max_tip_error_to_checkpoint_m, 1e3 * r100.tip_error_at_checkpoint_m, 1e3 * r100.final_tip_error_m,
                1e3 * r200.tip_error_at_checkpoint_m, 1e3 * r200.final_tip_error_m,
                r100.tip_error_at_checkpoint_m / r200.tip_error_at_checkpoint_m, r100.final_tip_error_m / r200.final_tip_error_m);
  }
  std::printf("\nConing, 1 deg half-angle, 10 Hz, at 100 Hz, attitude error after 60 s (rad):\n");
  sim::TrajectoryOptions coning;
  coning.coning_half_angle_rad = M_PI / 180.0;
  coning.coning_frequency_hz = 10.0;
  StrapdownOptions off = six;
  off.coning_compensation = false;
  const double drift_off = sim::replay_navigation("coning", coning, 100.0, 60.0, off).final_attitude_error_rad;
  const double drift_two = sim::replay_navigation("coning", coning, 100.0, 60.0, two).final_attitude_error_rad;
  const double drift_six = sim::replay_navigation("coning", coning, 100.0, 60.0, six).final_attitude_error_rad;
  std::printf("  uncompensated %.3e, 2-sample %.3e (%.0fx), 6-sample %.3e (%.0fx)\n", drift_off, drift_two,
              drift_off / drift_two, drift_six, drift_off / drift_six);
  std::printf("\nPivoting about the tip, 10 s at 100 Hz, max distance of the computed tip from the pivot (mm):\n");
  for (const char* name : {"pivot-roll", "pivot-pitch", "pivot-cone"}) {
    std::printf("  %-12s 6-sample %.2e, 2-sample %.2e\n", name,
                1e3 * sim::replay_navigation(name, sim::TrajectoryOptions{}, 100.0, 10.0, six).max_tip_distance_from_start_m,
                1e3 * sim::replay_navigation(name, sim::TrajectoryOptions{}, 100.0, 10.0, two).max_tip_distance_from_start_m);
  }
  return 0;
}
