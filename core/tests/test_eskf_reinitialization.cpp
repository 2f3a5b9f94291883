// The ESKF's consistency monitor (consistency_monitor.hpp) and its re-initialization from vision (eskf.hpp,
// "Re-initialization") on synthesized hand-3d runs (eskf_test_scenario.hpp).
#include "eskf_test_scenario.hpp"
#include "tiptrack/fusion/chi_square.hpp"
#include "tiptrack/fusion/consistency_monitor.hpp"
#include "tiptrack/fusion/integrity_monitor.hpp"

#include <gtest/gtest.h>

#include <random>

namespace tiptrack::fusion {
namespace {

using testing::make_scenario;
using testing::run_filter;
using testing::Scenario;
using testing::ScenarioConfig;

/// The tip error beyond which a consistent filter practically never is: √χ²₃(1 − 10⁻⁹) σ_max. Over a few
/// thousand epochs a consistent filter exceeds it with probability ~10⁻⁶; the alarm must cover every such epoch.
double far_outside_multiplier() { return std::sqrt(chi_square_quantile(1.0 - 1e-9, 3)); }

struct RunFigures {
  int missed = 0;            ///< true error > 1 mm without the alarm
  int far_outside_unalarmed = 0;
  double first_outside_s = -1.0;  ///< first epoch with the error beyond the monitor's bound
  double first_alarm_after_outside_s = -1.0;
  double last_over_1mm_s = -1.0;
  std::int64_t reinitializations = 0;
};

/// The scenario's options with the spec's σ for re-initializations (EskfOptions::from_imu with the spec).
EskfOptions with_spec(const Scenario& s) {
  EskfOptions options = s.options;
  const EskfOptions from_spec = EskfOptions::from_imu(s.model->noise_densities(), s.model->spec());
  options.reinitialization = from_spec.reinitialization;
  return options;
}

RunFigures run(const Scenario& s, const EskfOptions& options) {
  Eskf filter(options);
  IntegrityMonitor monitor;
  RunFigures out;
  std::int64_t accepted = 0;
  const double far = far_outside_multiplier();
  run_filter(filter, s, 3, [&](const Eskf& f, std::int64_t epoch) {
    const double t = epoch / s.config.imu_rate_hz;
    const bool anchored = f.diagnostics().accepted > accepted;
    accepted = f.diagnostics().accepted;
    const TipEstimate e = f.estimate();
    const IntegrityStatus status = monitor.update(e, anchored);
    const double error = (e.tip_position_n - s.tip_truth(static_cast<std::size_t>(epoch))).norm();
    if (error > 1e-3) {
      out.last_over_1mm_s = t;
      if (!status.alarm) ++out.missed;
    }
    if (error > far / kThreeSigmaNorm * status.tip_bound_m && !status.alarm) ++out.far_outside_unalarmed;
    if (out.first_outside_s < 0.0 && error > status.tip_bound_m) out.first_outside_s = t;
    if (out.first_outside_s >= 0.0 && out.first_alarm_after_outside_s < 0.0 && status.alarm) {
      out.first_alarm_after_outside_s = t;
    }
  });
  out.reinitializations = filter.diagnostics().reinitializations;
  return out;
}

/// hand-3d at 20 fps with shaft directions, the fixes 30 ms late; the IMU's increments scaled by 1 + scale_error
/// in both triads (a calibration whose scale factors are 1 % off).
Scenario bad_calibration(std::uint64_t seed, double scale_error, double duration_s = 10.0) {
  ScenarioConfig config;
  config.duration_s = duration_s;
  config.seed = seed;
  config.shaft = true;
  Scenario s = make_scenario(config);
  for (ImuIncrement& inc : s.measured) {
    inc.delta_theta *= 1.0 + scale_error;
    inc.delta_velocity *= 1.0 + scale_error;
  }
  return s;
}

// The specified bad start: 1 % scale error in both triads. Without the consistency test the filter gates out
// every fix and never re-acquires (tens of metres). With it: re-initialized from vision, the alarm up within
// 1 s of the first epoch outside the bound, no epoch over 1 mm unalarmed, and the error under 1 mm from 5 s on.
TEST(EskfReinitialization, BadCalibrationRecoversWithinFiveSeconds) {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    const Scenario s = bad_calibration(seed, 0.01);
    EskfOptions without = s.options;
    without.consistency.enabled = false;
    const RunFigures lost = run(s, without);
    EXPECT_GT(lost.last_over_1mm_s, 9.0) << "seed " << seed << ": without the test the filter should stay lost";
    EXPECT_EQ(lost.reinitializations, 0);

    const RunFigures r = run(s, with_spec(s));
    std::printf("seed %llu: outside the bound at %.2f s, alarm at %.2f s, last > 1 mm at %.2f s, %lld "
                "re-initializations, %d missed\n",
                static_cast<unsigned long long>(seed), r.first_outside_s, r.first_alarm_after_outside_s,
                r.last_over_1mm_s, static_cast<long long>(r.reinitializations), r.missed);
    EXPECT_GE(r.reinitializations, 1) << "seed " << seed;
    EXPECT_EQ(r.missed, 0) << "seed " << seed;
    EXPECT_EQ(r.far_outside_unalarmed, 0) << "seed " << seed;
    ASSERT_GE(r.first_outside_s, 0.0) << "seed " << seed;
    ASSERT_GE(r.first_alarm_after_outside_s, 0.0) << "seed " << seed;
    EXPECT_LE(r.first_alarm_after_outside_s - r.first_outside_s, 1.0) << "seed " << seed;
    EXPECT_LT(r.last_over_1mm_s, 5.0) << "seed " << seed;
  }
}

// A wrong start from the holder: 8 mm and 3° off while the filter is told 0.3 mm and 0.11°. The first fixes
// are gated, the run of gated fixes trips the test, and the re-initialized filter is under 1 mm well within 5 s.
TEST(EskfReinitialization, WrongInitialStateIsReacquiredFromVision) {
  ScenarioConfig config;
  config.duration_s = 6.0;
  config.shaft = true;
  Scenario s = make_scenario(config);
  s.initial.tip_position_n += Vec3(8e-3, -3e-3, 2e-3);
  s.initial.q_nb = quat_from_rotvec(Vec3(0.0, 3.0 * M_PI / 180.0, 0.0)) * s.initial.q_nb;
  const RunFigures r = run(s, with_spec(s));
  EXPECT_GE(r.reinitializations, 1);
  EXPECT_LT(r.last_over_1mm_s, 5.0);
  EXPECT_EQ(r.missed, 0);
  EXPECT_EQ(r.far_outside_unalarmed, 0);
}

// Over seeded runs of a consistent filter, with and without an outage, no epoch is far outside its covariance
// without the alarm, and the consistency test does not fire (a needless re-initialization costs accuracy).
TEST(EskfReinitialization, NoEpochFarOutsideItsCovarianceWithoutTheAlarm) {
  for (std::uint64_t seed : {1u, 2u, 3u, 4u}) {
    ScenarioConfig config;
    config.duration_s = 8.0;
    config.seed = seed;
    config.shaft = true;
    if (seed % 2 == 0) config.outages = {{3.0, 4.5}};
    const Scenario s = make_scenario(config);
    const RunFigures r = run(s, with_spec(s));
    EXPECT_EQ(r.far_outside_unalarmed, 0) << "seed " << seed;
    EXPECT_EQ(r.missed, 0) << "seed " << seed;
    EXPECT_EQ(r.reinitializations, 0) << "seed " << seed;
  }
}

// The window test against χ²_{3N}; one outlier (clipped at the gate) does not trip it, three gated fixes in a
// row do; consistent draws of χ²₃ practically never do.
TEST(EskfReinitialization, ConsistencyMonitorThresholds) {
  const double gate = chi_square_quantile(0.9999, 3);
  ConsistencyOptions options;
  ConsistencyMonitor monitor(options, gate);
  for (int i = 0; i < 9; ++i) EXPECT_FALSE(monitor.add_tip_fix(3.0, false));
  EXPECT_FALSE(monitor.add_tip_fix(1e6, true));  // an outlier: adds only the gate's 21.1
  EXPECT_NEAR(monitor.window_sum(), 27.0 + gate, 1e-9);
  EXPECT_NEAR(monitor.window_threshold(), chi_square_quantile(1.0 - 1e-6, 30), 1e-9);
  EXPECT_TRUE(monitor.consistent_since_reset());
  EXPECT_FALSE(monitor.add_tip_fix(1e6, true));
  EXPECT_TRUE(monitor.add_tip_fix(1e6, true));  // the third gated fix in a row
  EXPECT_TRUE(monitor.inconsistent());
  monitor.reset();
  EXPECT_FALSE(monitor.inconsistent());
  // A mean NIS of 9 (σ 1.7× what the covariance says) trips the window within 10 fixes.
  int fixes = 0;
  while (!monitor.add_tip_fix(9.0, false) && fixes < 20) ++fixes;
  EXPECT_LT(fixes, 10);
  // 100 000 consistent fixes: the union bound gives ≤ 0.1 expected trips; none with this seed.
  monitor.reset();
  std::mt19937_64 rng(7);
  std::chi_squared_distribution<double> chi2(3.0);
  int trips = 0;
  for (int i = 0; i < 100000; ++i) {
    const double nis = chi2(rng);
    if (monitor.add_tip_fix(nis, nis > gate)) {
      ++trips;
      monitor.reset();
    }
  }
  EXPECT_EQ(trips, 0);
  EXPECT_THROW(ConsistencyMonitor(ConsistencyOptions{true, 0}, gate), std::invalid_argument);
}

}  // namespace
}  // namespace tiptrack::fusion
