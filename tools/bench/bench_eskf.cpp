// Throughput of TipTrack's ESKF on one core.
//   build/<dir>/tools/bench/bench_eskf [--quick]
// Data: 60 s of hand-3d at 100 Hz from core/sim with the calibrated 3DM-GX1 error model (white noise and bias
// drift, saturation off), pre-synthesized so that only the filter is timed; tip fixes from the truth with a
// 0.15 mm σ. Reported, best of 5 repetitions:
//  - mechanization alone (nav::TipNavigator::update), for reference;
//  - ESKF propagations per second: nominal (the same mechanization on bias-corrected increments) AND the
//    covariance P ← ΦPΦᵀ + Q at every IMU sample, plus the snapshot for the replay history; for the 15-state
//    core and for all 25 states (scale factors, time offset, lever arm), and with snapshots every 4th epoch;
//  - camera updates per second: a tip fix applied on time (at the newest epoch: Joseph update, injection,
//    navigator rebuild), and 70 ms late (the same plus the replay of 7 epochs).
//  - heap allocations (global operator new) inside the timed propagate/update loops: must be 0 (the filter
//    uses fixed-size Eigen types and rings allocated at construction; Eigen's fixed-size types never allocate).
// Output: one line per figure, then the same as JSON on the last line.
#include "tiptrack/fusion/eskf.hpp"
#include "tiptrack/imu/imu_error_model.hpp"
#include "tiptrack/imu/imu_spec.hpp"
#include "tiptrack/nav/tip_navigator.hpp"
#include "tiptrack/sim/imu_synthesizer.hpp"
#include "tiptrack/sim/trajectory.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <new>
#include <cstdio>
#include <cstring>
#include <functional>
#include <memory>
#include <random>
#include <string>
#include <vector>

namespace {
std::atomic<long long> g_allocations{0};
}  // namespace

// Counting replacements of the global allocation functions (this executable only).
void* operator new(std::size_t size) {
  ++g_allocations;
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

using namespace tiptrack;
using namespace tiptrack::fusion;

namespace {

long long g_allocations_in_loops = 0;

using Clock = std::chrono::steady_clock;

struct Data {
  std::vector<ImuIncrement> increments;
  std::vector<Vec3> tip_truth;  // per epoch 0..N
  TipInitialState initial;
  EskfOptions options;
};

Data make_data(double duration_s) {
  sim::TrajectoryOptions trajectory_options;
  trajectory_options.duration_s = duration_s + 1.0;
  const auto trajectory =
      std::shared_ptr<const sim::Trajectory>(sim::make_trajectory("hand-3d", trajectory_options));
  sim::SynthesisConfig config;
  const sim::ImuSynthesizer synthesizer(trajectory, config);
  // The spec beside this source (tools/bench/ → rig/tiptrack/data/imu_specs/).
  const std::string source = __FILE__;
  const std::string root = source.substr(0, source.rfind("/tools/bench/"));
  const imu::ImuSpec spec = imu::load_imu_spec(root + "/rig/tiptrack/data/imu_specs/3dm-gx1.yaml");
  imu::ErrorSwitches switches;
  switches.deterministic = switches.thermal = switches.bandwidth = switches.saturation = false;
  imu::ImuErrorModel model(spec, imu::ImuParameters::ideal(), switches, 7);
  Data data;
  const auto steps = static_cast<std::int64_t>(duration_s * config.rate_hz);
  const KinematicState tip0 = synthesizer.tip_truth(0.0);
  data.tip_truth.push_back(tip0.position);
  for (std::int64_t k = 1; k <= steps; ++k) {
    data.increments.push_back(model.measure(synthesizer.increment(k), 25.0));
    data.tip_truth.push_back(synthesizer.tip_truth(synthesizer.sample_time(k)).position);
  }
  data.initial.tip_position_n = tip0.position;
  data.initial.tip_velocity_n = tip0.velocity;
  data.initial.q_nb = tip0.q_nb;
  data.initial.omega_b = tip0.omega_b;
  data.options = EskfOptions::from_imu(model.noise_densities());
  return data;
}

double best_rate(int repetitions, const std::function<std::int64_t()>& body_returning_count_and_seconds,
                 const std::function<double()>& seconds_of_last) {
  double best = 0.0;
  for (int r = 0; r < repetitions; ++r) {
    const std::int64_t count = body_returning_count_and_seconds();
    best = std::max(best, static_cast<double>(count) / seconds_of_last());
  }
  return best;
}

double mechanization_rate(const Data& data, std::int64_t total, int repetitions) {
  double seconds = 0.0, sink = 0.0;
  const double rate = best_rate(
      repetitions,
      [&] {
        const auto start = Clock::now();
        std::int64_t n = 0;
        while (n < total) {
          nav::TipNavigator navigator(nav::NavState{}, nav::default_lever_arm());
          for (const ImuIncrement& increment : data.increments) {
            sink += navigator.update(increment).position.x();
            if (++n == total) break;
          }
        }
        seconds = std::chrono::duration<double>(Clock::now() - start).count();
        return n;
      },
      [&] { return seconds; });
  if (sink == 12345.678) std::printf(" ");
  return rate;
}

double propagation_rate(const Data& data, const EskfOptions& options, std::int64_t total, int repetitions) {
  Eskf filter(options);
  double seconds = 0.0, sink = 0.0;
  const double rate = best_rate(
      repetitions,
      [&] {
        std::int64_t n = 0;
        double elapsed = 0.0;
        while (n < total) {
          filter.reset(data.initial);  // (not timed) keeps P and the state in range between loops
          const long long allocations = g_allocations.load();
          const auto start = Clock::now();
          for (const ImuIncrement& increment : data.increments) {
            filter.propagate(increment);
            if (++n == total) break;
          }
          elapsed += std::chrono::duration<double>(Clock::now() - start).count();
          g_allocations_in_loops += g_allocations.load() - allocations;
          sink += filter.nominal().imu.position.x();
        }
        seconds = elapsed;
        return n;
      },
      [&] { return seconds; });
  if (sink == 12345.678) std::printf(" ");
  return rate;
}

/// Tip fixes at 20 Hz (every 5th epoch), `delay` epochs late; returns updates per second (update calls only).
double update_rate(const Data& data, const EskfOptions& options, int delay, int repetitions, double* tip_rms_mm) {
  Eskf filter(options);
  std::mt19937_64 rng(3);
  std::normal_distribution<double> normal(0.0, 0.15e-3);
  std::vector<TipPositionMeasurement> fixes;
  for (std::size_t k = 5; k < data.tip_truth.size(); k += 5) {
    TipPositionMeasurement m;
    m.t_ns = data.increments[k - 1].t_ns;
    m.position_n = data.tip_truth[k] + Vec3(normal(rng), normal(rng), normal(rng));
    m.covariance = Mat3::Identity() * 0.15e-3 * 0.15e-3;
    fixes.push_back(m);
  }
  double best = 0.0;
  for (int r = 0; r < repetitions; ++r) {
    filter.reset(data.initial);
    double seconds = 0.0, sum_sq = 0.0;
    std::int64_t updates = 0;
    for (std::size_t k = 1; k <= data.increments.size(); ++k) {
      filter.propagate(data.increments[k - 1]);
      const std::size_t due = k - static_cast<std::size_t>(delay);
      if (due >= 5 && due % 5 == 0 && due / 5 - 1 < fixes.size()) {
        const long long allocations = g_allocations.load();
        const auto start = Clock::now();
        filter.update_tip_position(fixes[due / 5 - 1]);
        seconds += std::chrono::duration<double>(Clock::now() - start).count();
        g_allocations_in_loops += g_allocations.load() - allocations;
        ++updates;
      }
      sum_sq += (filter.estimate().tip_position_n - data.tip_truth[k]).squaredNorm();
    }
    *tip_rms_mm = std::sqrt(sum_sq / static_cast<double>(data.increments.size())) * 1e3;
    best = std::max(best, static_cast<double>(updates) / seconds);
  }
  return best;
}

}  // namespace

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::strcmp(argv[1], "--quick") == 0;
  const Data data = make_data(quick ? 10.0 : 60.0);
  const std::int64_t total = quick ? 200000 : 2000000;
  const int repetitions = quick ? 2 : 5;

  EskfOptions all = data.options;
  all.blocks.gyro_scale = all.blocks.accel_scale = all.blocks.time_offset = all.blocks.lever_arm = true;
  EskfOptions strided = data.options;
  strided.snapshot_stride = 4;

  const double mechanization = mechanization_rate(data, total, repetitions);
  const double core = propagation_rate(data, data.options, total, repetitions);
  const double full = propagation_rate(data, all, total, repetitions);
  const double core_strided = propagation_rate(data, strided, total, repetitions);
  double rms_on_time = 0.0, rms_late = 0.0, rms_full = 0.0;
  const double on_time = update_rate(data, data.options, 0, repetitions, &rms_on_time);
  const double late = update_rate(data, data.options, 7, repetitions, &rms_late);
  const double on_time_full = update_rate(data, all, 0, repetitions, &rms_full);

  std::printf("mechanization alone (TipNavigator)        %12.0f samples/s\n", mechanization);
  std::printf("ESKF propagate, 15 states                 %12.0f propagations/s (nominal + covariance + snapshot)\n", core);
  std::printf("ESKF propagate, 25 states (all blocks)    %12.0f propagations/s\n", full);
  std::printf("ESKF propagate, 15 states, stride-4 snaps %12.0f propagations/s\n", core_strided);
  std::printf("tip update on time, 15 states             %12.0f updates/s (tip RMS %.3f mm)\n", on_time, rms_on_time);
  std::printf("tip update 70 ms late (7-epoch replay)    %12.0f updates/s (tip RMS %.3f mm)\n", late, rms_late);
  std::printf("tip update on time, 25 states             %12.0f updates/s (tip RMS %.3f mm)\n", on_time_full, rms_full);
  std::printf("heap allocations in the timed propagate/update calls: %lld\n", g_allocations_in_loops);
  std::printf("{\"mechanization_per_s\": %.0f, \"propagations_per_s_15\": %.0f, \"propagations_per_s_25\": %.0f, "
              "\"propagations_per_s_15_stride4\": %.0f, \"updates_per_s_on_time\": %.0f, \"updates_per_s_late_70ms\": %.0f, "
              "\"updates_per_s_on_time_25\": %.0f, \"allocations_in_timed_calls\": %lld}\n",
              mechanization, core, full, core_strided, on_time, late, on_time_full, g_allocations_in_loops);
  return 0;
}
