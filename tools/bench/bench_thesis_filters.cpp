// Accuracy of the thesis' filters (continuous, switch, modified) and the two references (vision-only,
// sdins-only), with TipTrack's ESKF for comparison (--filters …,eskf), against TRUTH on synthesized runs: the scenario of core/tests/test_thesis_ekf_scenario.hpp
// (3dm-gx1 calibrated unit, tip measurements = truth + N(0, σ² I) at the camera rate; no rendering or
// detection — the full pipeline is `tiptrack sim-trial`). Prints a markdown table of tip RMS (mean ± std
// over seeds), mm, and attitude RMS, deg, scored from t = 1 s on.
//
//   build/<dir>/tools/bench/bench_thesis_filters [--trajectory hand-3d] [--duration 60] [--seeds 5]
//       [--fps 16,10,5] [--sigma-mm 0.3] [--propagation strapdown|first-order] [--velocity-epoch latest|midpoint]
//       [--velocity-sigma 0] [--no-velocity] [--no-align] [--horizon 1] [--filters continuous,switch,...]
//       [--ideal-imu | --uncalibrated] [--no-tremor] [--no-bandwidth] [--no-jitter] [--continuous-frame-noise]
//       [--gravity-error m/s²]
#include "../../core/tests/test_thesis_ekf_scenario.hpp"
#include "tiptrack/fusion/eskf.hpp"

#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

using namespace tiptrack;
using namespace tiptrack::fusion;

namespace {

std::vector<std::string> split(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream stream(text);
  std::string item;
  while (std::getline(stream, item, ',')) out.push_back(item);
  return out;
}

struct Stats {
  double mean = 0.0, std = 0.0;
};
Stats stats(const std::vector<double>& v) {
  Stats s;
  for (double x : v) s.mean += x;
  s.mean /= static_cast<double>(v.size());
  for (double x : v) s.std += (x - s.mean) * (x - s.mean);
  s.std = v.size() > 1 ? std::sqrt(s.std / static_cast<double>(v.size() - 1)) : 0.0;
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  thesis_testing::ScenarioConfig config;
  config.duration_s = 60.0;
  int seeds = 5;
  std::vector<double> rates = {16.0, 10.0, 5.0};
  std::vector<std::string> filters = {"modified", "switch", "continuous", "vision-only", "sdins-only"};
  TipFilterSettings base;
  // The built-ins plus TipTrack's ESKF (for comparison; its own figures are in docs/benchmarks.md).
  TipFilterFactory factory;
  factory.add("eskf", [](const TipFilterSettings& s) {
    EskfOptions options = EskfOptions::from_imu(s.imu_noise);
    options.lever_arm_b = s.lever_arm_b;
    options.strapdown = s.strapdown;
    options.gyro_range_rad_s = s.gyro_range_rad_s;
    options.accel_range_m_s2 = s.accel_range_m_s2;
    return std::make_unique<Eskf>(options);
  });
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    const auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "%s needs a value\n", arg.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (arg == "--trajectory") config.trajectory = next();
    else if (arg == "--duration") config.duration_s = std::stod(next());
    else if (arg == "--seeds") seeds = std::stoi(next());
    else if (arg == "--sigma-mm") config.vision_sigma_m = 1e-3 * std::stod(next());
    else if (arg == "--fps") {
      rates.clear();
      for (const std::string& r : split(next())) rates.push_back(std::stod(r));
    } else if (arg == "--filters") filters = split(next());
    else if (arg == "--propagation") base.thesis_propagation = next() == "first-order" ? ThesisPropagation::kFirstOrder : ThesisPropagation::kStrapdown;
    else if (arg == "--velocity-epoch") base.vision_velocity.epoch = next() == "midpoint" ? VisionVelocityEpoch::kMidpoint : VisionVelocityEpoch::kLatestFrame;
    else if (arg == "--velocity-sigma") base.vision_velocity.model_sigma_m_s = std::stod(next());
    else if (arg == "--no-velocity") base.vision_velocity.enabled = false;
    else if (arg == "--no-align") base.align_measurement_time = false;
    else if (arg == "--horizon") base.thesis_noise_inflation.bias_horizon_s = std::stod(next());
    else if (arg == "--uncalibrated") config.calibrated = false;
    else if (arg == "--ideal-imu") config.imu_errors = false;
    else if (arg == "--no-tremor") config.tremor = false;
    else if (arg == "--no-bandwidth") config.bandwidth = false;
    else if (arg == "--no-jitter") config.jitter = false;
    else if (arg == "--gravity-error") base.strapdown.gravity_n.z() += std::stod(next());
    else if (arg == "--continuous-frame-noise") base.continuous_noise = ContinuousNoise::kFrameNoise;
    else {
      std::fprintf(stderr, "unknown argument %s\n", arg.c_str());
      return 2;
    }
  }
  std::printf("| camera | filter | tip RMS [mm] | tip max [mm] | attitude RMS [deg] | NEES (3 dof) | vs vision [mm] | roughness [µm] |\n");
  std::printf("|---|---|---|---|---|---|---|---|\n");
  for (const double fps : rates) {
    config.camera_fps = fps;
    std::vector<thesis_testing::Scenario> scenarios;
    for (int seed = 1; seed <= seeds; ++seed) {
      config.seed = static_cast<std::uint64_t>(seed);
      scenarios.push_back(thesis_testing::make_scenario(config));
    }
    for (const std::string& name : filters) {
      std::vector<double> rms, max, att, nees, vision, rough;
      for (const thesis_testing::Scenario& scenario : scenarios) {
        TipFilterSettings settings = base;
        settings.lever_arm_b = scenario.lever_arm_b;
        settings.imu_noise = scenario.imu_noise;
        settings.gyro_range_rad_s = scenario.gyro_range_rad_s;
        settings.accel_range_m_s2 = scenario.accel_range_m_s2;
        const auto filter = factory.make(name, settings);
        const thesis_testing::RunResult r = thesis_testing::run_filter(*filter, scenario);
        rms.push_back(r.tip_rms_m * 1e3);
        max.push_back(r.tip_max_m * 1e3);
        att.push_back(r.attitude_rms_rad * 180.0 / M_PI);
        nees.push_back(r.nees_mean);
        vision.push_back(r.vision_rms_m * 1e3);
        rough.push_back(r.roughness_m * 1e6);
      }
      const Stats s = stats(rms), m = stats(max), a = stats(att), n = stats(nees), v = stats(vision), g = stats(rough);
      std::printf("| %g fps | %s | %.3f ± %.3f | %.2f ± %.2f | %.3f ± %.3f | %.2f | %.3f ± %.3f | %.1f |\n", fps,
                  name.c_str(), s.mean, s.std, m.mean, m.std, a.mean, a.std, n.mean, v.mean, v.std, g.mean);
    }
  }
  return 0;
}
