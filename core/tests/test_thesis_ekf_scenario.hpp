#pragma once
// Shared scenario of the thesis-filter tests: a synthesized trajectory, IMU increments with the 3dm-gx1
// error model (calibrated unit: its deterministic errors removed by the model's inverse, as the thesis'
// factory-calibrated 3DM-GX1, §2.3.1; white noise, bias instability, RRW, quantization, bandwidth and
// sampling jitter remain), and tip measurements from truth plus Gaussian noise at the camera rate.
#include "tiptrack/common/rotation.hpp"
#include "tiptrack/fusion/filter_factory.hpp"
#include "tiptrack/fusion/tip_filter.hpp"
#include "tiptrack/imu/imu_error_model.hpp"
#include "tiptrack/imu/imu_parameters.hpp"
#include "tiptrack/imu/imu_spec.hpp"
#include "tiptrack/sim/imu_synthesizer.hpp"
#include "tiptrack/sim/trajectory.hpp"

#include <algorithm>
#include <functional>
#include <cmath>
#include <memory>
#include <random>
#include <string>
#include <vector>

namespace tiptrack::fusion::thesis_testing {

struct ScenarioConfig {
  std::string trajectory = "hand-3d";
  double duration_s = 10.0;
  double camera_fps = 16.0;
  double vision_sigma_m = 0.3e-3;  ///< per axis
  bool imu_errors = true;
  bool calibrated = true;
  std::uint64_t seed = 1;
  bool tremor = true;  ///< physiological tremor of the trajectory (0.2 mm / 0.1° at 2.5–17 Hz)
  bool bandwidth = true;  ///< the sensors' low-pass (gyro 30 Hz, accel 45 Hz at 100 Hz): not invertible
  bool jitter = true;     ///< the spec's 50 µs sampling jitter (increments over true, not nominal, intervals)
};

struct Scenario {
  ScenarioConfig config;
  std::vector<ImuIncrement> increments;  ///< samples 1 … N (t_ns of sample k = k/rate)
  std::vector<KinematicState> truth;     ///< tip truth at each increment's t_ns
  std::vector<TipPositionMeasurement> frames;
  std::vector<Vec3> frame_truth;
  TipInitialState initial;
  imu::ImuNoiseDensities imu_noise;
  double gyro_range_rad_s = 0.0, accel_range_m_s2 = 0.0;
  Vec3 lever_arm_b = Vec3(0.0, 0.0, 0.15);
};

/// The tip-fix noise of the thesis-filter tests (σ per axis) and the RMS of the fixes' 3-D error it gives.
inline constexpr double kSigma = 0.3e-3;
inline const double kVisionRms = kSigma * std::sqrt(3.0);

/// The planar pre-designed path seen at `fps` with fixes of σ kSigma.
inline ScenarioConfig planar(double fps = 16.0) {
  ScenarioConfig c;
  c.trajectory = "planar-path";
  c.camera_fps = fps;
  c.vision_sigma_m = kSigma;
  return c;
}

inline imu::ImuSpec gx1_spec() {
  return imu::load_imu_spec(std::string(TIPTRACK_DATA_DIR) + "/imu_specs/3dm-gx1.yaml");
}

inline Scenario make_scenario(const ScenarioConfig& config) {
  Scenario s;
  s.config = config;
  sim::TrajectoryOptions trajectory_options;
  trajectory_options.seed = config.seed;
  trajectory_options.duration_s = config.duration_s;
  if (!config.tremor) {
    trajectory_options.tremor_position_amplitude_m = 0.0;
    trajectory_options.tremor_attitude_amplitude_rad = 0.0;
  }
  const auto trajectory =
      std::shared_ptr<const sim::Trajectory>(sim::make_trajectory(config.trajectory, trajectory_options));
  const imu::ImuSpec spec = gx1_spec();
  sim::SynthesisConfig synthesis;
  synthesis.rate_hz = spec.sample_rate_hz;
  synthesis.tip_offset_b = s.lever_arm_b;
  synthesis.jitter_sigma_s = config.imu_errors && config.jitter ? spec.sample_jitter_sigma_s : 0.0;
  synthesis.seed = config.seed + 11;
  const sim::ImuSynthesizer synthesizer(trajectory, synthesis);
  imu::ErrorSwitches switches = imu::ErrorSwitches::all_on();
  switches.bandwidth = config.bandwidth;
  imu::ImuErrorModel model(spec, imu::draw_imu_parameters(spec, config.seed + 23), switches, config.seed + 37);
  s.imu_noise = model.noise_densities();
  s.gyro_range_rad_s = spec.gyro.range;
  s.accel_range_m_s2 = spec.accel.range;

  const auto samples = static_cast<std::int64_t>(std::llround(config.duration_s * synthesis.rate_hz));
  s.increments.reserve(samples);
  s.truth.reserve(samples);
  for (std::int64_t k = 1; k <= samples; ++k) {
    ImuIncrement increment = synthesizer.increment(k);
    if (config.imu_errors) {
      increment = model.measure(increment, 25.0);
      if (config.calibrated) increment = model.correct(increment);
      increment.t_ns = synthesizer.sample_time_ns(k);
      increment.dt = 1.0 / synthesis.rate_hz;
    }
    s.increments.push_back(increment);
    s.truth.push_back(synthesizer.tip_truth(synthesizer.sample_time(k)));
  }

  std::mt19937_64 rng(config.seed + 51);
  std::normal_distribution<double> normal(0.0, 1.0);
  const auto frame_count = static_cast<std::int64_t>(std::floor(config.duration_s * config.camera_fps));
  for (std::int64_t l = 0; l <= frame_count; ++l) {
    const std::int64_t t_ns = seconds_to_ns(static_cast<double>(l) / config.camera_fps);
    const Vec3 truth = synthesizer.tip_truth(ns_to_seconds(t_ns)).position;
    TipPositionMeasurement frame;
    frame.t_ns = t_ns;
    frame.position_n = truth + config.vision_sigma_m * Vec3(normal(rng), normal(rng), normal(rng));
    frame.covariance = config.vision_sigma_m * config.vision_sigma_m * Mat3::Identity();
    s.frames.push_back(frame);
    s.frame_truth.push_back(truth);
  }

  const KinematicState tip0 = synthesizer.tip_truth(0.0);
  s.initial.t_ns = 0;
  s.initial.tip_position_n = tip0.position;
  s.initial.tip_velocity_n = tip0.velocity;
  s.initial.q_nb = tip0.q_nb;
  s.initial.omega_b = tip0.omega_b;
  return s;
}

struct RunResult {
  std::vector<TipEstimate> estimates;  ///< after each increment (and the updates due by then)
  std::vector<double> tip_error_m;
  std::vector<double> attitude_error_rad;
  double tip_rms_m = 0.0, tip_max_m = 0.0, attitude_rms_rad = 0.0;
  double nees_mean = 0.0;  ///< 3-dof tip NEES averaged over the scored samples (NaN without covariance)
  /// The thesis' metric (Table 8): RMS distance of the output track from the VISION fixes, at the frames'
  /// times (output interpolated between the IMU epochs around each frame).
  double vision_rms_m = 0.0;
  /// Roughness: RMS of the second difference of (output − truth) over one IMU step — the "crinkles" of §4.3.
  double roughness_m = 0.0;
  int accepted = 0, rejected = 0;
};

/// Run a filter over the scenario: after each increment, every frame with t ≤ that increment's time is
/// applied, then the estimate is scored against truth (from `score_after_s` on).
inline RunResult run_filter(TipFilter& filter, const Scenario& s, double score_after_s = 1.0) {
  RunResult r;
  filter.reset(s.initial);
  std::size_t next_frame = 0;
  while (next_frame < s.frames.size() && s.frames[next_frame].t_ns <= s.initial.t_ns) {
    filter.update_tip_position(s.frames[next_frame++]);
  }
  double sum_sq = 0.0, att_sq = 0.0, nees = 0.0;
  int scored = 0;
  for (std::size_t i = 0; i < s.increments.size(); ++i) {
    filter.propagate(s.increments[i]);
    while (next_frame < s.frames.size() && s.frames[next_frame].t_ns <= s.increments[i].t_ns) {
      const UpdateOutcome outcome = filter.update_tip_position(s.frames[next_frame++]);
      if (outcome == UpdateOutcome::kAccepted) ++r.accepted;
      if (outcome == UpdateOutcome::kRejectedByGate) ++r.rejected;
    }
    const TipEstimate e = filter.estimate();
    r.estimates.push_back(e);
    const Vec3 error = e.tip_position_n - s.truth[i].position;
    r.tip_error_m.push_back(error.norm());
    r.attitude_error_rad.push_back(rotation_angle_between(e.q_nb, s.truth[i].q_nb));
    if (ns_to_seconds(s.increments[i].t_ns) >= score_after_s) {
      sum_sq += error.squaredNorm();
      att_sq += r.attitude_error_rad.back() * r.attitude_error_rad.back();
      r.tip_max_m = std::max(r.tip_max_m, error.norm());
      nees += error.dot(e.tip_position_covariance.ldlt().solve(error));
      ++scored;
    }
  }
  // Against vision, at the frames' times.
  double vision_sq = 0.0;
  int vision_count = 0;
  for (const TipPositionMeasurement& frame : s.frames) {
    if (ns_to_seconds(frame.t_ns) < score_after_s) continue;
    const auto after = std::lower_bound(s.increments.begin(), s.increments.end(), frame.t_ns,
                                        [](const ImuIncrement& inc, std::int64_t t) { return inc.t_ns < t; });
    if (after == s.increments.begin() || after == s.increments.end()) continue;
    const std::size_t k = static_cast<std::size_t>(after - s.increments.begin());
    const double w = static_cast<double>(frame.t_ns - s.increments[k - 1].t_ns) /
                     static_cast<double>(s.increments[k].t_ns - s.increments[k - 1].t_ns);
    const Vec3 output = (1.0 - w) * r.estimates[k - 1].tip_position_n + w * r.estimates[k].tip_position_n;
    vision_sq += (output - frame.position_n).squaredNorm();
    ++vision_count;
  }
  r.vision_rms_m = std::sqrt(vision_sq / std::max(vision_count, 1));
  double rough_sq = 0.0;
  int rough_count = 0;
  for (std::size_t i = 2; i < r.estimates.size(); ++i) {
    if (ns_to_seconds(s.increments[i - 2].t_ns) < score_after_s) continue;
    const Vec3 e0 = r.estimates[i - 2].tip_position_n - s.truth[i - 2].position;
    const Vec3 e1 = r.estimates[i - 1].tip_position_n - s.truth[i - 1].position;
    const Vec3 e2 = r.estimates[i].tip_position_n - s.truth[i].position;
    rough_sq += (e2 - 2.0 * e1 + e0).squaredNorm();
    ++rough_count;
  }
  r.roughness_m = std::sqrt(rough_sq / std::max(rough_count, 1));
  r.tip_rms_m = std::sqrt(sum_sq / scored);
  r.attitude_rms_rad = std::sqrt(att_sq / scored);
  r.nees_mean = nees / scored;
  return r;
}

inline TipFilterSettings settings_for(const Scenario& s) {
  TipFilterSettings settings;
  settings.lever_arm_b = s.lever_arm_b;
  settings.imu_noise = s.imu_noise;
  settings.gyro_range_rad_s = s.gyro_range_rad_s;
  settings.accel_range_m_s2 = s.accel_range_m_s2;
  return settings;
}

/// RMS of the 3-D error of the raw frames against truth (the vision noise itself, ≈ σ √3).
inline double frame_rms_m(const Scenario& s) {
  double sum = 0.0;
  for (std::size_t l = 0; l < s.frames.size(); ++l) sum += (s.frames[l].position_n - s.frame_truth[l]).squaredNorm();
  return std::sqrt(sum / static_cast<double>(s.frames.size()));
}

}  // namespace tiptrack::fusion::thesis_testing
