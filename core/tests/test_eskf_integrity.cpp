// The integrity monitor (integrity_monitor.hpp) on the ESKF during vision outages.
#include "eskf_test_scenario.hpp"
#include "tiptrack/fusion/chi_square.hpp"
#include "tiptrack/fusion/integrity_monitor.hpp"

#include <gtest/gtest.h>

#include <random>

namespace tiptrack::fusion {
namespace {

using testing::make_scenario;
using testing::run_filter;
using testing::Scenario;
using testing::ScenarioConfig;

struct OutageRun {
  double first_alarm_s = -1.0;           ///< first raise after the outage began
  double first_true_exceedance_s = -1.0; ///< first epoch with true tip error > 1 mm
  double cleared_s = -1.0;               ///< alarm cleared after the outage
  int alarm_epochs_before_outage = 0;
  int missed_epochs = 0;                 ///< true error > 1 mm while no alarm
  double max_error_m = 0.0;
};

OutageRun run_with_outage(std::uint64_t seed, double start_s, double end_s) {
  ScenarioConfig config;
  config.duration_s = 8.0;
  config.seed = seed;
  config.outages = {{start_s, end_s}};
  const Scenario s = make_scenario(config);
  Eskf filter(s.options);
  IntegrityMonitor monitor;
  OutageRun out;
  std::int64_t accepted = 0;
  run_filter(filter, s, 0, [&](const Eskf& f, std::int64_t epoch) {
    const double t = epoch / config.imu_rate_hz;
    const bool anchored = f.diagnostics().accepted > accepted;
    accepted = f.diagnostics().accepted;
    const IntegrityStatus status = monitor.update(f.estimate(), anchored);
    const double error = (f.estimate().tip_position_n - s.tip_truth(static_cast<std::size_t>(epoch))).norm();
    out.max_error_m = std::max(out.max_error_m, error);
    if (t < start_s && status.alarm && t > 1.0 + IntegrityOptions{}.clear_dwell_s) ++out.alarm_epochs_before_outage;
    if (t >= start_s && status.raised && out.first_alarm_s < 0.0) out.first_alarm_s = t;
    if (error > 1e-3 && out.first_true_exceedance_s < 0.0) out.first_true_exceedance_s = t;
    if (error > 1e-3 && !status.alarm) ++out.missed_epochs;
    if (t >= end_s && status.cleared && out.cleared_s < 0.0) out.cleared_s = t;
  });
  return out;
}

// All cameras out for 2 s (3–5 s) on hand-3d with the calibrated 3DM-GX1: the alarm is raised before the
// true tip error first exceeds 1 mm, no epoch has the true error above 1 mm without an alarm, and the alarm
// clears within 0.5 s plus the clearing dwell after the fixes return. Before the outage, no alarm (after the
// start-up: the initial bound, then the dwell).
// Measured without the dwell: alarm at 3.08–3.09 s, true error first > 1 mm at 3.19–3.48 s, cleared at 5.00 s
// (seeds 1–3); with the default 1 s dwell the clear moves to 6.0 s.
TEST(EskfIntegrity, AlarmPrecedesTheTrueErrorAndClearsAfterReanchoring) {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    const OutageRun r = run_with_outage(seed, 3.0, 5.0);
    EXPECT_EQ(r.alarm_epochs_before_outage, 0) << "seed " << seed;
    ASSERT_GT(r.first_alarm_s, 0.0) << "seed " << seed;
    ASSERT_GT(r.first_true_exceedance_s, 0.0) << "seed " << seed << ": the outage should be long enough to matter";
    EXPECT_LT(r.first_alarm_s, r.first_true_exceedance_s) << "seed " << seed;
    EXPECT_EQ(r.missed_epochs, 0) << "seed " << seed;
    ASSERT_GT(r.cleared_s, 0.0) << "seed " << seed;
    EXPECT_LT(r.cleared_s, 5.5 + IntegrityOptions{}.clear_dwell_s) << "seed " << seed;
    std::printf("seed %llu: alarm %.2f s, true error > 1 mm at %.2f s, cleared %.2f s, max error %.2f mm\n",
                static_cast<unsigned long long>(seed), r.first_alarm_s, r.first_true_exceedance_s, r.cleared_s,
                r.max_error_m * 1e3);
  }
}

// The bounds: k·√λ_max, attitude limit in radians; non-finite covariances alarm; re-zero resets.
TEST(EskfIntegrity, BoundsHysteresisAndReset) {
  // The default multiplier bounds the 3-D norm at the 3σ probability.
  EXPECT_NEAR(IntegrityOptions{}.sigma_multiplier, std::sqrt(chi_square_quantile(0.9973002, 3)), 1e-4);
  IntegrityOptions options;
  options.sigma_multiplier = 3.0;
  options.norm_quantile_bound = false;  // the norm quantile: NormQuantileBoundHoldsItsProbability
  options.anchor_fixes = 1;
  options.clear_fraction = 0.8;
  options.clear_dwell_s = 0.0;  // the dwell: test_integrity_hysteresis.cpp
  IntegrityMonitor monitor(options);
  TipEstimate e;
  e.valid = true;
  e.tip_position_covariance = Vec3(1e-8, 4e-8, 1e-8).asDiagonal();  // σ_max = 0.2 mm → 3σ = 0.6 mm
  e.attitude_covariance = Mat3::Identity() * 1e-8;
  IntegrityStatus s = monitor.update(e, true);
  EXPECT_FALSE(s.alarm);
  EXPECT_NEAR(s.tip_bound_m, 0.6e-3, 1e-12);
  e.tip_position_covariance(1, 1) = std::pow(0.35e-3, 2);  // 3σ = 1.05 mm
  s = monitor.update(e, false);
  EXPECT_TRUE(s.alarm);
  EXPECT_TRUE(s.raised);
  e.tip_position_covariance(1, 1) = std::pow(0.3e-3, 2);  // 0.9 mm: inside the limit but not below 0.8 mm
  EXPECT_TRUE(monitor.update(e, true).alarm);
  e.tip_position_covariance(1, 1) = std::pow(0.25e-3, 2);  // 0.75 mm, anchored before: clears
  s = monitor.update(e, false);
  EXPECT_FALSE(s.alarm);
  EXPECT_TRUE(s.cleared);
  e.attitude_covariance = Mat3::Identity() * std::pow(0.4 * M_PI / 180.0, 2);  // 3σ = 1.2°
  EXPECT_TRUE(monitor.update(e, true).alarm);
  monitor.reset();
  EXPECT_FALSE(monitor.alarm());
  e.tip_position_covariance(0, 0) = std::nan("");
  e.attitude_covariance = Mat3::Identity() * 1e-8;
  EXPECT_TRUE(monitor.update(e, true).alarm);
  EXPECT_THROW(IntegrityMonitor(IntegrityOptions{0.0}), std::invalid_argument);
  IntegrityOptions no_anchor;
  no_anchor.anchor_fixes = 0;
  EXPECT_THROW(IntegrityMonitor{no_anchor}, std::invalid_argument);
}

// The default bound is the radius holding 99.73 % of N(0, P): exact for an isotropic P (3.7625σ) and for one
// dominant eigenvalue (3σ), and within the Monte Carlo error for the shapes between (10⁶ draws: the tail
// fraction's σ is √(0.0027/10⁶) = 5.2e-5; tolerance 4σ plus 5 % of 0.0027 for Pearson's approximation).
TEST(EskfIntegrity, NormQuantileBoundHoldsItsProbability) {
  const IntegrityMonitor monitor;
  EXPECT_NEAR(monitor.bound_of(Mat3::Identity() * 1e-8), kThreeSigmaNorm * 1e-4, 1e-8);
  EXPECT_NEAR(monitor.bound_of(Vec3(1e-8, 0.0, 0.0).asDiagonal()), 3.0 * 1e-4, 1e-8);
  std::mt19937_64 rng(11);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (const Vec3& lambda : {Vec3(1.0, 0.25, 0.05), Vec3(1.0, 1.0, 0.1), Vec3(1.0, 0.5, 0.5), Vec3(1.0, 0.04, 0.01)}) {
    const Mat3 covariance = (lambda * 1e-8).asDiagonal();
    const double rho = monitor.bound_of(covariance);
    EXPECT_LT(rho, kThreeSigmaNorm * 1e-4 + 1e-12);  // never above the worst-case bound
    const int draws = 1000000;
    int outside = 0;
    for (int i = 0; i < draws; ++i) {
      const Vec3 e(std::sqrt(lambda[0]) * normal(rng), std::sqrt(lambda[1]) * normal(rng),
                   std::sqrt(lambda[2]) * normal(rng));
      outside += e.norm() * 1e-4 > rho ? 1 : 0;
    }
    EXPECT_NEAR(static_cast<double>(outside) / draws, 1.0 - 0.9973, 4.0 * 5.2e-5 + 0.05 * 0.0027)
        << "eigenvalues " << lambda.transpose();
  }
}

// Re-anchoring after an outage takes anchor_fixes accepted vision measurements, however small the bound.
TEST(EskfIntegrity, ClearingWaitsForTheAnchorFixes) {
  IntegrityOptions options;
  options.anchor_fixes = 3;
  options.clear_dwell_s = 0.0;
  IntegrityMonitor monitor(options);
  TipEstimate e;
  e.valid = true;
  e.attitude_covariance = Mat3::Identity() * 1e-8;
  e.tip_position_covariance = Mat3::Identity() * std::pow(0.5e-3, 2);  // 1.5 mm
  EXPECT_TRUE(monitor.update(e, false).raised);
  e.tip_position_covariance = Mat3::Identity() * std::pow(0.1e-3, 2);  // 0.3 mm
  EXPECT_TRUE(monitor.update(e, true).alarm);   // 1 fix
  EXPECT_TRUE(monitor.update(e, false).alarm);  // none
  EXPECT_TRUE(monitor.update(e, true).alarm);   // 2
  const IntegrityStatus s = monitor.update(e, true);  // 3
  EXPECT_FALSE(s.alarm);
  EXPECT_TRUE(s.cleared);
}

// A re-zero in the holder (TipFilter::reset) after an outage brings the filter back to its initial
// covariance, and with the monitor reset the alarm state follows it.
TEST(EskfIntegrity, RezeroInTheHolderResetsTheFilter) {
  ScenarioConfig config;
  config.duration_s = 3.0;
  config.outages = {{0.0, 10.0}};  // no vision at all
  const Scenario s = make_scenario(config);
  Eskf filter(s.options);
  IntegrityMonitor monitor;
  run_filter(filter, s, 0, [&](const Eskf& f, std::int64_t) { monitor.update(f.estimate(), false); });
  EXPECT_TRUE(monitor.alarm());
  TipInitialState holder = s.initial;
  holder.position_sigma_m = 0.1e-3;
  holder.attitude_sigma_rad = 1e-3;
  filter.reset(holder);
  monitor.reset();
  EXPECT_FALSE(monitor.update(filter.estimate(), false).alarm);
  EXPECT_EQ(filter.epoch(), 0);
  EXPECT_LT(IntegrityMonitor::bound(filter.estimate().tip_position_covariance, 3.0), 1e-3);
}

// Gyro saturation: seed 4 of hand-3d swings at up to 138 °/s about x at t ≈ 5.4 s; with the gyro's range
// set to ±120 °/s (the 3DM-GX1's ±300 °/s is above every hand-3d draw since the trajectory's rates were
// bounded to a hand's) the sensor clips for tens of milliseconds. Without the range check the clipped rate
// turns the attitude unnoticed, the next fixes are gated out and the filter is lost (tip error > 10 mm). With
// it (EskfOptions::from_imu(…, spec)) the covariance covers the clipped epochs: the fixes are accepted, no
// epoch has the true error above 1 mm without an alarm, and the error is back below 1 mm in the last second.
// Without the check but with the consistency test (the default), the gated fixes re-initialize the filter from
// vision: the error stays under 10 mm (measured 6.4 mm, against 266 mm without either), but the three gated
// fixes the test waits for (0.15 s at 20 fps) leave epochs over 1 mm unalarmed (measured 6; at most the 15
// epochs of those 0.15 s): the range check, not the re-initialization, is what covers clipping.
TEST(EskfIntegrity, SaturatedGyroIsCoveredByTheCovariance) {
  ScenarioConfig config;
  config.duration_s = 7.0;
  config.seed = 4;
  config.saturation = true;
  config.gyro_range_rad_s = 120.0 * M_PI / 180.0;
  Scenario s = make_scenario(config);
  const imu::ImuSpec spec = s.model->spec();
  double final_error_checked = 0.0;
  auto run = [&](bool check, double* max_error_after, int* missed, std::int64_t* saturated, bool consistency = false) {
    EskfOptions options = check ? EskfOptions::from_imu(s.model->noise_densities(), spec) : s.options;
    options.lever_arm_b = s.options.lever_arm_b;
    options.consistency.enabled = consistency;
    Eskf filter(options);
    IntegrityMonitor monitor;
    std::int64_t accepted = 0;
    *max_error_after = 0.0;
    *missed = 0;
    run_filter(filter, s, 0, [&](const Eskf& f, std::int64_t epoch) {
      const bool anchored = f.diagnostics().accepted > accepted;
      accepted = f.diagnostics().accepted;
      const IntegrityStatus status = monitor.update(f.estimate(), anchored);
      const double error = (f.estimate().tip_position_n - s.tip_truth(static_cast<std::size_t>(epoch))).norm();
      if (epoch > 450) *max_error_after = std::max(*max_error_after, error);
      if (check && epoch > 600) final_error_checked = std::max(final_error_checked, error);
      if (error > 1e-3 && !status.alarm) ++*missed;
    });
    *saturated = filter.diagnostics().saturated_epochs;
  };
  double error_checked = 0.0, error_unchecked = 0.0;
  int missed_checked = 0, missed_unchecked = 0;
  std::int64_t saturated_checked = 0, saturated_unchecked = 0;
  run(true, &error_checked, &missed_checked, &saturated_checked);
  run(false, &error_unchecked, &missed_unchecked, &saturated_unchecked);
  EXPECT_GT(saturated_checked, 3);
  EXPECT_EQ(saturated_unchecked, 0);
  EXPECT_GT(error_unchecked, 10e-3);
  EXPECT_LT(error_checked, 10e-3);
  EXPECT_LT(final_error_checked, 1e-3);
  EXPECT_EQ(missed_checked, 0);
  double error_reinitialized = 0.0;
  int missed_reinitialized = 0;
  std::int64_t saturated_reinitialized = 0;
  run(false, &error_reinitialized, &missed_reinitialized, &saturated_reinitialized, true);
  EXPECT_LT(error_reinitialized, 10e-3);
  EXPECT_LE(missed_reinitialized, 15);
  std::printf("saturation, unchecked with re-initialization: max tip error after 4.5 s %.2f mm, %d missed\n",
              error_reinitialized * 1e3, missed_reinitialized);
  std::printf("saturation: %lld clipped epochs; max tip error after 4.5 s %.3f mm with the check, %.1f mm without\n",
              static_cast<long long>(saturated_checked), error_checked * 1e3, error_unchecked * 1e3);
}

}  // namespace
}  // namespace tiptrack::fusion
