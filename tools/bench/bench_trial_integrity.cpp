// Integrity of the ESKF in the simulated trial: over seeds, with two of the four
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
//
// Continuity (--continuity): the alarm's false episodes beside its missed samples (definitions:
// core/include/tiptrack/fusion/trial_continuity.hpp), over seeds of 60 s on hand-3d:
//   - 20 fps without occlusion, 20 fps with the occlusion scenario (two cameras for 2 s at 15 s, all four for
//     1 s at 40 s), 5 fps without occlusion: false-alarm episodes per minute of normal running, the alarm's
//     share of normal running, the shortest and longest false episodes, state changes at most per second,
//     missed samples, re-initializations;
//   - the trade-off on the same inputs: sigma multiplier k × clearing dwell, against false episodes and
//     missed samples;
//   - the corrupted calibration (1 % scale error in both triads): missed samples, the first epoch whose true
//     error is outside the monitor's bound and the alarm's lag after it, the last epoch over 1 mm.
//   build/<dir>/tools/bench/bench_trial_integrity --continuity [--seeds 20] [--duration 60] [--threads 2]
//       [--only-5fps-and-calibration | --only-20fps]   (the 5 fps and corrupted-calibration cases alone, or the
//       20 fps cases and their sweep alone)
#include "tiptrack/fusion/sim_trial.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

using namespace tiptrack;
using namespace tiptrack::trial;

namespace {

struct Sums {
  double normal_s = 0.0, false_alarm_s = 0.0, alarm_normal_s = 0.0;
  int false_episodes = 0, max_changes_per_second = 0, runs = 0;
  double shortest = INFINITY, longest = 0.0, shortest_interval = INFINITY;
  std::int64_t missed = 0, reinitializations = 0;
  void add(const TrialMetrics& m) {
    const TrialContinuity& c = m.continuity;
    ++runs;
    normal_s += c.normal_running_s;
    false_alarm_s += c.false_alarm_s;
    alarm_normal_s += c.alarm_share * c.normal_running_s;
    false_episodes += c.false_episodes;
    max_changes_per_second = std::max(max_changes_per_second, c.max_state_changes_per_second);
    for (double d : c.false_episode_durations_s) {
      shortest = std::min(shortest, d);
      longest = std::max(longest, d);
    }
    shortest_interval = std::min(shortest_interval, c.shortest_state_interval_s);
    missed += m.alarm_missed_samples;
    reinitializations += m.reinitializations;
  }
  double per_minute() const { return normal_s > 0.0 ? false_episodes / (normal_s / 60.0) : 0.0; }
};

std::string seconds(double s) {
  if (!std::isfinite(s)) return "—";
  char b[32];
  std::snprintf(b, sizeof b, "%.2f", s);
  return b;
}

SimTrialOptions trial(std::uint64_t seed, double duration, double fps) {
  SimTrialOptions o;
  o.trajectory = "hand-3d";
  o.duration_s = duration;
  o.camera_fps = fps;
  o.seed = seed;
  return o;
}

void for_seeds(int seeds, std::uint64_t first_seed, int threads, const std::function<void(std::uint64_t)>& work) {
  std::atomic<int> next{0};
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) {
    pool.emplace_back([&] {
      for (int k = next++; k < seeds; k = next++) work(first_seed + static_cast<std::uint64_t>(k));
    });
  }
  for (std::thread& t : pool) t.join();
}

int continuity(int seeds, std::uint64_t first_seed, double duration, int threads, bool only_defaults_at_5fps,
               bool only_20fps) {
  struct Threshold {
    const char* label;
    bool norm_quantile;
    double value;  // the probability of the norm quantile, or k of k·√λ_max
    bool steady = true;
  };
  const std::vector<Threshold> multipliers = {{"k·√λmax, k = 3.7625", false, fusion::kThreeSigmaNorm},
                                              {"k·√λmax, k = 3.7625, no steady state", false, fusion::kThreeSigmaNorm, false},
                                              {"norm quantile 0.999", true, 0.999},
                                              {"norm quantile 0.9973", true, 0.9973},
                                              {"norm quantile 0.9973, no steady state", true, 0.9973, false},
                                              {"norm quantile 0.995", true, 0.995},
                                              {"norm quantile 0.995, no steady state", true, 0.995, false},
                                              {"norm quantile 0.99", true, 0.99}};
  const std::vector<double> dwells = {0.0, 0.25, 0.5, 1.0, 2.0};
  enum Case { kClear20, kOccluded20, kClear5, kCases };
  const char* names[kCases] = {"20 fps, no occlusion", "20 fps, occlusions (2 cams 2 s at 15 s, 4 cams 1 s at 40 s)",
                               "5 fps, no occlusion"};
  std::vector<Sums> defaults(kCases);
  std::vector<std::vector<Sums>> sweep(multipliers.size() * dwells.size(), std::vector<Sums>(2));
  struct BadStart {
    std::uint64_t seed;
    double fps, first_outside_s, alarm_lag_s, last_over_s;
    std::int64_t missed, reinitializations;
    double back_under_s = -1.0;      // first epoch from which the error stays under 1 mm for 1 s
    double over_share_after_5s = 0.0, rms_after_5s_m = 0.0, max_after_5s_m = 0.0, alarm_share_after_5s = 0.0;
  };
  std::vector<BadStart> bad;
  std::mutex mutex;
  for_seeds(seeds, first_seed, threads, [&](std::uint64_t seed) {
    for (int c = 0; c < kCases; ++c) {
      if (only_defaults_at_5fps && c != kClear5) continue;
      if (only_20fps && c == kClear5) continue;
      SimTrialOptions o = trial(seed, duration, c == kClear5 ? 5.0 : 20.0);
      if (c == kOccluded20) {
        const int first = static_cast<int>(seed % 4);
        o.occlusions = {{first, 15.0, 17.0}, {(first + 1) % 4, 15.0, 17.0}};
        for (int cam = 0; cam < 4; ++cam) o.occlusions.push_back({cam, 40.0, 41.0});
      }
      const TrialInputs inputs = make_trial_inputs(o);
      TrialRunOptions r;
      r.pcrb = false;
      r.keep_series = false;
      const TrialMetrics m = run_trial_filter(inputs, "eskf", r).metrics;
      std::vector<TrialMetrics> swept;
      if (c != kClear5) {
        for (const Threshold& k : multipliers) {
          for (double dwell : dwells) {
            TrialRunOptions s = r;
            s.integrity.norm_quantile_bound = k.norm_quantile;
            if (k.norm_quantile) s.integrity.bound_probability = k.value;
            else s.integrity.sigma_multiplier = k.value;
            if (!k.steady) s.integrity.steady_raises = 0;
            s.integrity.clear_dwell_s = dwell;
            swept.push_back(run_trial_filter(inputs, "eskf", s).metrics);
          }
        }
      }
      std::lock_guard<std::mutex> lock(mutex);
      defaults[static_cast<std::size_t>(c)].add(m);
      for (std::size_t i = 0; i < swept.size(); ++i) sweep[i][c == kClear20 ? 0 : 1].add(swept[i]);
      std::fprintf(stderr, "seed %llu %s: false %d (%.2f/min), share %.3f, missed %lld, reinit %lld\n",
                   static_cast<unsigned long long>(seed), names[c], m.continuity.false_episodes,
                   m.continuity.false_episodes_per_minute, m.continuity.alarm_share,
                   static_cast<long long>(m.alarm_missed_samples), static_cast<long long>(m.reinitializations));
    }
    for (double fps : {20.0, 5.0}) {
      if (only_20fps) break;
      SimTrialOptions o = trial(seed, std::min(duration, 20.0), fps);
      o.gyro_calibration_scale_error = 0.01;
      o.accel_calibration_scale_error = 0.01;
      TrialRunOptions r;
      r.pcrb = false;
      const TrialRun run = run_sim_trial(o, {}, r);
      BadStart b{seed, fps, -1.0, -1.0, -1.0, run.metrics.alarm_missed_samples, run.metrics.reinitializations};
      const TrialSeries& s = run.series;
      std::size_t late = 0, under_run = 0;
      double sum2 = 0.0;
      for (std::size_t i = 0; i < s.t_s.size(); ++i) {
        const double e = s.tip_error_m[i];
        if (b.first_outside_s < 0.0 && e > s.tip_bound_m[i]) b.first_outside_s = s.t_s[i];
        if (b.first_outside_s >= 0.0 && b.alarm_lag_s < 0.0 && s.alarm[i]) b.alarm_lag_s = s.t_s[i] - b.first_outside_s;
        if (!(e <= 1e-3)) b.last_over_s = s.t_s[i];
        under_run = e <= 1e-3 ? under_run + 1 : 0;
        if (b.back_under_s < 0.0 && under_run == 100) b.back_under_s = s.t_s[i + 1 - 100];
        if (s.t_s[i] >= 5.0) {
          ++late;
          sum2 += e * e;
          b.max_after_5s_m = std::max(b.max_after_5s_m, e);
          b.over_share_after_5s += e > 1e-3 ? 1.0 : 0.0;
          b.alarm_share_after_5s += s.alarm[i] ? 1.0 : 0.0;
        }
      }
      if (late > 0) {
        b.rms_after_5s_m = std::sqrt(sum2 / late);
        b.over_share_after_5s /= late;
        b.alarm_share_after_5s /= late;
      }
      std::lock_guard<std::mutex> lock(mutex);
      bad.push_back(b);
    }
  });

  std::printf("### Continuity, hand-3d, %d seeds × %g s (defaults: bound = %s %.4f, clear dwell %.2f s, steady after %d "
              "raises in %.0f s, steady dwell %.1f s)\n\n",
              seeds, duration, fusion::IntegrityOptions{}.norm_quantile_bound ? "norm quantile" : "k·√λmax, k =",
              fusion::IntegrityOptions{}.norm_quantile_bound ? fusion::IntegrityOptions{}.bound_probability
                                                             : fusion::IntegrityOptions{}.sigma_multiplier,
              fusion::IntegrityOptions{}.clear_dwell_s,
              fusion::IntegrityOptions{}.steady_raises, fusion::IntegrityOptions{}.steady_window_s,
              fusion::IntegrityOptions{}.steady_clear_dwell_s);
  std::printf("| case | normal running, min | false episodes | per minute | alarm share of normal running | shortest / "
              "longest false episode, s | state changes in 1 s (max) | shortest interval between changes, s | missed "
              "samples | re-initializations |\n|---|---|---|---|---|---|---|---|---|---|\n");
  for (int c = 0; c < kCases; ++c) {
    const Sums& x = defaults[static_cast<std::size_t>(c)];
    if (x.runs == 0) continue;
    std::printf("| %s | %.1f | %d | **%.2f** | %.1f %% | %s / %s | %d | %s | **%lld** | %lld |\n", names[c],
                x.normal_s / 60.0, x.false_episodes, x.per_minute(), 100.0 * x.alarm_normal_s / std::max(x.normal_s, 1e-9),
                seconds(x.shortest).c_str(), seconds(x.runs && x.longest > 0.0 ? x.longest : NAN).c_str(),
                x.max_changes_per_second, seconds(x.shortest_interval).c_str(), static_cast<long long>(x.missed),
                static_cast<long long>(x.reinitializations));
  }
  if (!only_defaults_at_5fps) {
    std::printf("\n### Trade-off at 20 fps (same inputs): false episodes per minute of normal running / alarm share / "
                "missed samples\n\n| bound \\ clear dwell |");
    for (double d : dwells) std::printf(" %.2f s, no occlusion | %.2f s, occlusions |", d, d);
    std::printf("\n|---|");
    for (std::size_t i = 0; i < dwells.size(); ++i) std::printf("---|---|");
    std::printf("\n");
    for (std::size_t a = 0; a < multipliers.size(); ++a) {
      std::printf("| %s |", multipliers[a].label);
      for (std::size_t b = 0; b < dwells.size(); ++b) {
        for (int c = 0; c < 2; ++c) {
          const Sums& x = sweep[a * dwells.size() + b][static_cast<std::size_t>(c)];
          std::printf(" %.2f / %.1f %% / %lld |", x.per_minute(), 100.0 * x.alarm_normal_s / std::max(x.normal_s, 1e-9),
                      static_cast<long long>(x.missed));
        }
      }
      std::printf("\n");
    }
  }
  std::sort(bad.begin(), bad.end(), [](const BadStart& a, const BadStart& b) {
    return a.fps != b.fps ? a.fps > b.fps : a.seed < b.seed;
  });
  std::printf("\n### Corrupted calibration: 1 %% scale error in both triads, hand-3d, %g s\n\n| fps | seeds | missed "
              "samples | first epoch outside the bound, s (max) | alarm lag after it, s (max) | under 1 mm for 1 s "
              "from, s (median / max) | seeds under 1 mm within 5 s | epochs > 1 mm after 5 s | tip RMS after 5 s, mm "
              "(median / max) | max error after 5 s, mm (median / max) | alarm share after 5 s (median) | last epoch "
              "> 1 mm, s (median / max) | re-initializations (median) |\n|---|---|---|---|---|---|---|---|---|---|---|"
              "---|---|\n",
              std::min(duration, 20.0));
  for (double fps : {20.0, 5.0}) {
    std::int64_t missed = 0;
    double first = -1.0, lag = -1.0;
    std::vector<double> last, reinit, back, rms, worst, alarm_share;
    double over = 0.0;
    int recovered = 0;
    for (const BadStart& b : bad) {
      if (b.fps != fps) continue;
      back.push_back(b.back_under_s < 0.0 ? INFINITY : b.back_under_s);
      recovered += b.back_under_s >= 0.0 && b.back_under_s <= 5.0 ? 1 : 0;
      rms.push_back(b.rms_after_5s_m * 1e3);
      worst.push_back(b.max_after_5s_m * 1e3);
      alarm_share.push_back(b.alarm_share_after_5s);
      over += b.over_share_after_5s;
      missed += b.missed;
      first = std::max(first, b.first_outside_s);
      lag = std::max(lag, b.alarm_lag_s);
      last.push_back(b.last_over_s);
      reinit.push_back(static_cast<double>(b.reinitializations));
      std::fprintf(stderr, "bad calibration %g fps seed %llu: missed %lld, outside at %.2f s, lag %.2f s, last > 1 mm "
                   "%.2f s, reinit %lld\n", fps, static_cast<unsigned long long>(b.seed),
                   static_cast<long long>(b.missed), b.first_outside_s, b.alarm_lag_s, b.last_over_s,
                   static_cast<long long>(b.reinitializations));
    }
    if (last.empty()) continue;
    for (auto* v : {&last, &reinit, &back, &rms, &worst, &alarm_share}) std::sort(v->begin(), v->end());
    const std::size_t mid = last.size() / 2;
    std::printf("| %g | %zu | **%lld** | %s | %s | %s / %s | %d | %.2f %% | %.3f / %.3f | %.2f / %.2f | %.2f | %s / %s | %g "
                "|\n",
                fps, last.size(), static_cast<long long>(missed), seconds(first).c_str(), seconds(lag).c_str(),
                seconds(back[mid]).c_str(), seconds(back.back()).c_str(), recovered, 100.0 * over / last.size(),
                rms[mid], rms.back(), worst[mid], worst.back(), alarm_share[mid], seconds(last[mid]).c_str(),
                seconds(last.back()).c_str(), reinit[mid]);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]) == "--continuity") {
      int seeds = 20, threads = 1;
      std::uint64_t first_seed = 1;
      double duration = 60.0;
      bool only_5fps = false;
      for (int j = 1; j + 1 < argc; ++j) {
        const std::string arg = argv[j];
        if (arg == "--seeds") seeds = std::stoi(argv[j + 1]);
        else if (arg == "--first-seed") first_seed = std::stoull(argv[j + 1]);
        else if (arg == "--duration") duration = std::stod(argv[j + 1]);
        else if (arg == "--threads") threads = std::max(1, std::stoi(argv[j + 1]));
      }
      bool only_20fps = false;
      for (int j = 1; j < argc; ++j) {
        if (std::string(argv[j]) == "--only-5fps-and-calibration") only_5fps = true;
        if (std::string(argv[j]) == "--only-20fps") only_20fps = true;
      }
      return continuity(seeds, first_seed, duration, threads, only_5fps, only_20fps);
    }
  }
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
