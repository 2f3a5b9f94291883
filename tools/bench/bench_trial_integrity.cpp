// Integrity of the ESKF in the simulated trial (issue 4 acceptance 4): over seeds, with two of the four
// cameras occluded for 2 s and with all four occluded for 1 s, count the epochs whose true tip error exceeds
// 1 mm while no alarm is raised (must be 0), and report the alarm episodes around the occlusion.
// Run: rendering, detection and triangulation for real (core/fusion/trial_inputs.hpp).
//
//   build/<dir>/tools/bench/bench_trial_integrity [--seeds 20] [--first-seed 1] [--trajectory hand-3d]
//       [--duration 20] [--fps 16] [--at 8] [--filter eskf] [--sigma-multiplier 3.7625]
// --sigma-multiplier: k of the monitor's bound k·√λ_max; the default, 3.7625 = √χ²₃(0.9973), bounds the norm
// of the 3-D error at 99.73 % (integrity_monitor.hpp; the missed-sample count is about the norm); 3 is the
// per-axis 3σ.
// The occluded pair rotates with the seed: cameras (s mod 4, s + 1 mod 4), i.e. adjacent and opposite-ish
// views in turn.
#include "tiptrack/fusion/sim_trial.hpp"

#include <algorithm>
#include <cstdio>
#include <string>

using namespace tiptrack;
using namespace tiptrack::trial;

int main(int argc, char** argv) {
  int seeds = 20;
  std::uint64_t first_seed = 1;
  std::string trajectory = "hand-3d", filter = "eskf";
  double duration = 20.0, fps = 16.0, at = 8.0, sigma_multiplier = fusion::IntegrityOptions{}.sigma_multiplier;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string arg = argv[i], value = argv[i + 1];
    if (arg == "--seeds") seeds = std::stoi(value);
    else if (arg == "--first-seed") first_seed = std::stoull(value);
    else if (arg == "--trajectory") trajectory = value;
    else if (arg == "--duration") duration = std::stod(value);
    else if (arg == "--fps") fps = std::stod(value);
    else if (arg == "--at") at = std::stod(value);
    else if (arg == "--filter") filter = value;
    else if (arg == "--sigma-multiplier") sigma_multiplier = std::stod(value);
    else {
      std::fprintf(stderr, "unknown argument %s\n", arg.c_str());
      return 2;
    }
  }
  std::printf("| scenario | seeds | samples > 1 mm without alarm | epochs > 1 mm | alarm epochs | max true error in the "
              "outage's alarm, mm (median / max) | alarm lead: first > 1 mm − alarm start, s (min) |\n"
              "|---|---|---|---|---|---|---|\n");
  for (const int scenario : {2, 4}) {
    std::int64_t missed = 0, over = 0, alarmed = 0;
    std::vector<double> peak;
    double min_lead = 1e9;
    for (int k = 0; k < seeds; ++k) {
      SimTrialOptions o;
      o.trajectory = trajectory;
      o.duration_s = duration;
      o.camera_fps = fps;
      o.seed = first_seed + static_cast<std::uint64_t>(k);
      o.filter = filter;
      const double length = scenario == 2 ? 2.0 : 1.0;
      if (scenario == 2) {
        const int first = static_cast<int>(o.seed % 4);
        o.occlusions = {{first, at, at + length}, {(first + 1) % 4, at, at + length}};
      } else {
        for (int c = 0; c < 4; ++c) o.occlusions.push_back({c, at, at + length});
      }
      TrialRunOptions r;
      r.pcrb = false;
      r.integrity.sigma_multiplier = sigma_multiplier;
      const TrialRun run = run_sim_trial(o, {}, r);
      missed += run.metrics.alarm_missed_samples;
      alarmed += run.metrics.alarm_samples;
      double first_over = -1.0, episode_start = -1.0, episode_peak = 0.0;
      for (std::size_t i = 0; i < run.series.t_s.size(); ++i) {
        const double e = run.series.tip_error_m[i];
        if (!(e <= 1e-3)) {
          ++over;
          if (first_over < 0.0 && run.series.t_s[i] >= at) first_over = run.series.t_s[i];
        }
      }
      for (const AlarmEpisode& e : run.metrics.alarm_episodes) {
        if (e.end_s > at && e.start_s < at + length + 0.5) {
          if (episode_start < 0.0) episode_start = e.start_s;
          episode_peak = std::max(episode_peak, e.max_true_error_mm);
        }
      }
      peak.push_back(episode_peak);
      if (first_over >= 0.0 && episode_start >= 0.0) min_lead = std::min(min_lead, first_over - episode_start);
      std::fprintf(stderr, "scenario %d seed %llu: missed %lld, alarm at %.2f s, first > 1 mm at %.2f s, peak %.2f mm\n",
                   scenario, static_cast<unsigned long long>(o.seed),
                   static_cast<long long>(run.metrics.alarm_missed_samples), episode_start, first_over, episode_peak);
    }
    std::sort(peak.begin(), peak.end());
    std::printf("| %s for %s s at %g s | %d | **%lld** | %lld | %lld | %.2f / %.2f | %s |\n",
                scenario == 2 ? "2 of 4 cameras" : "all 4 cameras", scenario == 2 ? "2" : "1", at, seeds,
                static_cast<long long>(missed), static_cast<long long>(over), static_cast<long long>(alarmed),
                peak[peak.size() / 2], peak.back(), min_lead < 1e8 ? std::to_string(min_lead).c_str() : "no error > 1 mm");
  }
  return 0;
}
