// The simulated trial (core/fusion, sim_trial*.hpp and trial_*.hpp) on short runs, the IMU bandwidth compensation, the GM-bank drift bound of
// the ESKF's process noise, the factory's six names and the hand-3d rate bound.
#include "tiptrack/common/biquad.hpp"
#include "tiptrack/fusion/eskf_options.hpp"
#include "tiptrack/fusion/filter_factory.hpp"
#include "tiptrack/fusion/imu_bandwidth_compensator.hpp"
#include "tiptrack/imu/gauss_markov.hpp"
#include "tiptrack/imu/imu_error_model.hpp"
#include "tiptrack/imu/imu_spec.hpp"
#include "tiptrack/sim/trajectory.hpp"
#include "tiptrack/fusion/sim_trial.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <complex>

using namespace tiptrack;
using namespace tiptrack::trial;

namespace {

imu::ImuSpec gx1() { return imu::load_imu_spec(default_imu_spec_path()); }

std::complex<double> response(const double* taps, int count, double f, double fs) {
  std::complex<double> sum = 0.0;
  for (int i = 0; i < count; ++i) sum += taps[i] * std::exp(std::complex<double>(0.0, -2.0 * M_PI * f / fs * i));
  return sum;
}

std::complex<double> biquad_response(const BiquadCoefficients& c, double f, double fs) {
  const double b[3] = {c.b0, c.b1, c.b2}, a[3] = {1.0, c.a1, c.a2};
  return response(b, 3, f, fs) / response(a, 3, f, fs);
}

}  // namespace

TEST(ImuBandwidthCompensation, InvertsTheModelsLowPassAcrossTheMotionBand) {
  const imu::ImuSpec spec = gx1();
  const fusion::ImuBandwidthCompensator compensator(spec);
  const double fs = spec.sample_rate_hz;
  const BiquadCoefficients gyro =
      BiquadCoefficients::butterworth_lowpass(imu::effective_bandwidth_hz(spec.gyro.bandwidth_hz, fs), fs);
  const auto& taps = compensator.gyro_taps();
  // C(1) = 1: the random walks the filter integrates keep their density.
  EXPECT_NEAR(response(taps.data(), fusion::kCompensatorTaps, 0.0, fs).real(), 1.0, 1e-12);
  // The figures of imu_bandwidth_compensator.hpp. Uncompensated, the 30 Hz Butterworth is 6.5 % off at 2 Hz
  // (its 5.1 ms delay) — the error that sent the ESKF off on hand-3d.
  const auto residual = [&](double f) {
    return std::abs(biquad_response(gyro, f, fs) * response(taps.data(), fusion::kCompensatorTaps, f, fs) - 1.0);
  };
  EXPECT_GT(std::abs(biquad_response(gyro, 2.0, fs) - 1.0), 0.06);
  EXPECT_LT(residual(2.0), 1e-4);
  EXPECT_LT(residual(5.0), 5e-4);
  EXPECT_LT(residual(10.0), 0.012);
  EXPECT_LT(residual(17.0), 0.15);
}

TEST(ImuBandwidthCompensation, RecoversASlowRateThroughTheModel) {
  // A 1.5 Hz, 3 rad/s swing through the error model with only the bandwidth on: compensated increments follow
  // the truth to < 0.1 % of the amplitude, uncompensated ones lag by ≈ 5 % of it.
  const imu::ImuSpec spec = gx1();
  imu::ErrorSwitches switches = imu::ErrorSwitches::all_off();
  switches.bandwidth = true;
  imu::ImuErrorModel model(spec, imu::ImuParameters::ideal(), switches, 1);
  fusion::ImuBandwidthCompensator compensator(spec);
  const double h = 1.0 / spec.sample_rate_hz, w = 2.0 * M_PI * 1.5, amplitude = 3.0;
  double worst_compensated = 0.0, worst_raw = 0.0;
  for (int k = 1; k <= 400; ++k) {
    ImuIncrement truth;
    truth.dt = h;
    truth.t_ns = seconds_to_ns(k * h);
    const double angle = amplitude / w * (std::cos(w * (k - 1) * h) - std::cos(w * k * h));  // ∫ A sin(wt)
    truth.delta_theta = Vec3(angle, 0.0, 0.0);
    truth.delta_velocity = Vec3(0.0, 0.0, -9.80665 * h);
    const ImuIncrement measured = model.measure(truth, spec.reference_temperature_c);
    const ImuIncrement compensated = compensator.compensate(measured);
    if (k > 50) {
      worst_raw = std::max(worst_raw, std::abs(measured.delta_theta.x() - angle) / h);
      worst_compensated = std::max(worst_compensated, std::abs(compensated.delta_theta.x() - angle) / h);
    }
  }
  EXPECT_GT(worst_raw, 0.03 * amplitude);
  EXPECT_LT(worst_compensated, 1e-3 * amplitude);
}

TEST(EskfProcessNoise, BiasDriftBoundsTheGaussMarkovBank) {
  const imu::ImuSpec spec = gx1();
  const imu::ImuErrorModel model(spec, imu::ImuParameters::ideal(), imu::ErrorSwitches::all_on(), 1);
  const imu::ImuNoiseDensities d = model.noise_densities();
  double sum_inverse_tau = 0.0;
  for (int i = 0; i < 5; ++i) sum_inverse_tau += 1.0 / imu::gauss_markov_bank_tau(10.0, 1000.0, 5, i);
  const double sigma = d.gyro.bias_instability_sigma;
  const double expected = std::sqrt(2.0 * sigma * sigma / 5.0 * sum_inverse_tau + d.gyro.rate_random_walk * d.gyro.rate_random_walk);
  EXPECT_NEAR(fusion::bank_drift_density(d.gyro, spec.gyro), expected, 1e-12 * expected);
  const fusion::EskfOptions summary = fusion::EskfOptions::from_imu(d);
  const fusion::EskfOptions bounded = fusion::EskfOptions::from_imu(d, spec);
  // 2.93× in variance for 5 processes over 10–1000 s (the RRW adds a little to both).
  const double ratio = std::pow(bounded.noise.gyro_bias_drift / summary.noise.gyro_bias_drift, 2);
  EXPECT_GT(ratio, 2.7);
  EXPECT_LT(ratio, 3.0);
  EXPECT_GT(bounded.noise.accel_bias_drift, summary.noise.accel_bias_drift);
  EXPECT_DOUBLE_EQ(bounded.gyro_range_rad_s, spec.gyro.range);
}

TEST(FilterFactory, MakesAllSixTrialFiltersInOnePlace) {
  const imu::ImuSpec spec = gx1();
  const imu::ImuErrorModel model(spec, imu::ImuParameters::ideal(), imu::ErrorSwitches::all_on(), 1);
  fusion::TipFilterSettings settings;
  settings.imu_noise = model.noise_densities();
  settings.imu_spec = std::make_shared<const imu::ImuSpec>(spec);
  const fusion::TipFilterFactory factory;
  for (const char* name : {"continuous", "switch", "modified", "eskf", "vision-only", "sdins-only"}) {
    ASSERT_TRUE(factory.has(name)) << name;
    EXPECT_EQ(std::string(factory.make(name, settings)->name()), name);
  }
  const fusion::EskfOptions o = fusion::eskf_options(settings);
  EXPECT_DOUBLE_EQ(o.gyro_range_rad_s, spec.gyro.range);
  EXPECT_DOUBLE_EQ(o.noise.gyro_bias_drift, fusion::bank_drift_density(settings.imu_noise.gyro, spec.gyro));
  fusion::TipFilterSettings unset;
  EXPECT_THROW(factory.make("eskf", unset), std::invalid_argument);
}

TEST(HandMotion, BodyRateStaysInsideTheGyroRange) {
  // The rate bound of hand_motion_trajectory.cpp: 40 seeds × 60 s, sampled at 100 Hz, against the 3DM-GX1's
  // ±300 °/s (the unbounded draws reached 345 °/s).
  double largest = 0.0;
  for (std::uint64_t seed = 1; seed <= 40; ++seed) {
    sim::TrajectoryOptions o;
    o.seed = seed;
    const auto hand = sim::make_trajectory("hand-3d", o);
    for (int k = 0; k <= 6000; ++k) largest = std::max(largest, hand->tip_state(k * 0.01).omega_b.norm());
  }
  EXPECT_LT(largest * 180.0 / M_PI, 300.0);
  EXPECT_GT(largest * 180.0 / M_PI, 100.0);  // still a brisk hand motion
}

TEST(SimTrialOptions, ValidationNamesTheField) {
  SimTrialOptions o;
  o.occlusions.push_back({4, 1.0, 2.0});
  try {
    o.validate(4);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("occlusions.camera"), std::string::npos);
  }
  o.occlusions = {{1, 2.0, 1.0}};
  EXPECT_THROW(o.validate(4), std::invalid_argument);
  o.occlusions.clear();
  o.camera_fps = 0.0;
  EXPECT_THROW(o.validate(4), std::invalid_argument);
}

class SimTrialShortRun : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    SimTrialOptions o;
    o.trajectory = "hand-3d";
    o.duration_s = 4.0;
    o.camera_fps = 20.0;
    o.seed = 3;
    inputs_ = new TrialInputs(make_trial_inputs(o));
  }
  static void TearDownTestSuite() { delete inputs_; }
  static TrialInputs* inputs_;
};
TrialInputs* SimTrialShortRun::inputs_ = nullptr;

TEST_F(SimTrialShortRun, VisionDeliversConsistentFixes) {
  const VisionSummary& v = inputs_->vision;
  EXPECT_EQ(v.frame_sets, 80);
  EXPECT_GE(v.tip_fixes, 76);  // a fix needs ≥ 2 of 4 cameras
  // Sub-pixel detection (≈ 0.05 px) on the thesis rig: ≈ 0.1–0.2 mm per fix.
  EXPECT_LT(v.fix_error_rms_m, 0.4e-3);
  // The fixes against their own covariance: χ²₃ mean 3; over ~80 fixes ±0.8 (3σ) if consistent, and the pixel
  // σ floor (0.05 px) is allowed to make them up to 2× pessimistic.
  EXPECT_GT(v.fix_nees_mean, 0.7);
  EXPECT_LT(v.fix_nees_mean, 3.8);
  EXPECT_EQ(inputs_->epochs(), 400);
}

TEST_F(SimTrialShortRun, EskfTracksTheTipAtTheImuRateWithAnHonestCovariance) {
  const TrialRun run = run_trial_filter(*inputs_, "eskf");
  const TrialMetrics& m = run.metrics;
  EXPECT_NEAR(m.output_rate_hz, 100.0, 0.5);
  EXPECT_LT(m.tip_rms_mm, 0.35);
  EXPECT_LT(m.attitude_rms_deg, 0.3);
  EXPECT_EQ(m.alarm_missed_samples, 0);
  // NEES of the tip, 3 dof: over 4 s the samples are correlated (≈ one independent value per fix interval),
  // so the band is wide: [1, 6].
  EXPECT_GT(m.nees_mean, 1.0);
  EXPECT_LT(m.nees_mean, 6.0);
  EXPECT_GT(m.nis_mean, 1.0);
  EXPECT_LT(m.nis_mean, 6.0);
  EXPECT_EQ(m.fixes_accepted + m.fixes_rejected, inputs_->vision.tip_fixes);
  // The PCRB bounds the estimator given the fixes as delivered (pcrb.hpp, "Delayed measurements"): with the
  // camera latency the output is a longer prediction, and the bound is larger by as much, so the efficiency
  // stays near 1 with and without it (measured at 30 ms: 1.05 late, 1.06 on time; tip 0.26 / 0.19 mm).
  TrialInputs on_time = *inputs_;
  set_camera_latency(on_time, 0.0);
  const TrialMetrics t = run_trial_filter(on_time, "eskf").metrics;
  EXPECT_LT(t.tip_rms_mm, m.tip_rms_mm);
  for (const TrialMetrics* r : {&t, &m}) {
    EXPECT_GT(r->pcrb_efficiency, 0.8);
    EXPECT_LT(r->pcrb_efficiency, 1.35);
  }
  EXPECT_GT(m.tip_rms_mm / m.pcrb_efficiency, t.tip_rms_mm / t.pcrb_efficiency);  // the bounds themselves
}

TEST_F(SimTrialShortRun, EveryFilterRunsOnTheSameInputs) {
  TrialRunOptions options;
  options.pcrb = false;
  for (const char* name : {"continuous", "switch", "modified", "vision-only", "sdins-only"}) {
    const TrialMetrics m = run_trial_filter(*inputs_, name, options).metrics;
    EXPECT_TRUE(std::isfinite(m.tip_rms_mm)) << name;
    EXPECT_GT(m.samples, 390) << name;
  }
  const TrialMetrics sdins = run_trial_filter(*inputs_, "sdins-only", options).metrics;
  EXPECT_EQ(sdins.alarm_samples, sdins.samples);  // no covariance: the monitor never vouches for it
  EXPECT_EQ(sdins.alarm_missed_samples, 0);
  EXPECT_TRUE(std::isnan(run_trial_filter(*inputs_, "vision-only", options).metrics.attitude_rms_deg));
}

TEST(SimTrial, AllCamerasOccludedRaisesTheAlarmBeforeTheErrorExceedsAMillimetre) {
  SimTrialOptions o;
  o.trajectory = "hand-3d";
  o.duration_s = 3.5;
  o.camera_fps = 10.0;
  o.seed = 5;
  for (int c = 0; c < 4; ++c) o.occlusions.push_back({c, 1.5, 2.5});
  const TrialInputs inputs = make_trial_inputs(o);
  for (const auto& tip : inputs.tips) {
    const double t = ns_to_seconds(tip.t_ns);
    EXPECT_FALSE(t >= 1.5 && t < 2.5) << "a fix at " << t << " s while every camera is occluded";
  }
  const TrialRun run = run_trial_filter(inputs, "eskf");
  EXPECT_EQ(run.metrics.alarm_missed_samples, 0);
  ASSERT_FALSE(run.metrics.alarm_episodes.empty());
  bool covered = false;
  for (const AlarmEpisode& e : run.metrics.alarm_episodes) covered = covered || (e.start_s < 2.5 && e.end_s > 1.6);
  EXPECT_TRUE(covered);
  // Vision re-anchors after the outage: the tracker re-acquires and fixes resume.
  int after = 0;
  for (const auto& tip : inputs.tips) after += ns_to_seconds(tip.t_ns) > 2.6 ? 1 : 0;
  EXPECT_GE(after, 7);
}

TEST(SimTrial, SameSeedSameFigures) {
  SimTrialOptions o;
  o.trajectory = "planar-path";
  o.duration_s = 1.5;
  o.camera_fps = 10.0;
  o.seed = 9;
  TrialRunOptions r;
  r.pcrb = false;
  const TrialRun a = run_sim_trial(o, {}, r), b = run_sim_trial(o, {}, r);
  EXPECT_EQ(a.metrics.tip_rms_mm, b.metrics.tip_rms_mm);
  EXPECT_EQ(a.metrics.nees_mean, b.metrics.nees_mean);
}
