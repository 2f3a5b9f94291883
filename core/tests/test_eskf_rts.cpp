// The RTS smoother (rts_smoother.hpp) over stored runs.
#include "eskf_test_scenario.hpp"
#include "tiptrack/fusion/rts_smoother.hpp"

#include <gtest/gtest.h>

namespace tiptrack::fusion {
namespace {

using testing::make_scenario;
using testing::Scenario;
using testing::ScenarioConfig;

StoredRun stored(const Scenario& s) {
  StoredRun run;
  run.initial = s.initial;
  run.increments = s.measured;
  run.tip_positions = s.tips;
  run.shaft_directions = s.shafts;
  return run;
}

// 8 s of hand-3d with a 1 s outage (4–5 s), three seeds: the smoothed tip RMS is below the filtered one
// (overall and inside the outage) and its covariance is never larger (trace, every epoch). Measured:
// filter 2.24 / 2.39 / 0.58 mm RMS, smoother 0.24 / 0.25 / 0.31 mm; in the outage 6.30 → 0.62 mm (seed 1).
TEST(EskfRts, SmootherErrorIsBelowTheFilterError) {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    ScenarioConfig config;
    config.duration_s = 8.0;
    config.seed = seed;
    config.outages = {{4.0, 5.0}};
    const Scenario s = make_scenario(config);
    const SmoothedRun result = smooth_stored_run(s.options, stored(s));
    ASSERT_EQ(result.smoothed.size(), s.imu_truth.size());
    double filtered_sum = 0.0, smoothed_sum = 0.0, filtered_gap = 0.0, smoothed_gap = 0.0;
    int gap_count = 0;
    for (std::size_t k = 0; k < s.imu_truth.size(); ++k) {
      const Vec3 truth = s.tip_truth(k);
      const double ef = (result.filtered[k].tip_position_n - truth).squaredNorm();
      const double es = (result.smoothed[k].tip_position_n - truth).squaredNorm();
      filtered_sum += ef;
      smoothed_sum += es;
      const double t = k / config.imu_rate_hz;
      if (t >= 4.0 && t < 5.0) {
        filtered_gap += ef;
        smoothed_gap += es;
        ++gap_count;
      }
      EXPECT_LE(result.smoothed[k].tip_position_covariance.trace(),
                result.filtered[k].tip_position_covariance.trace() * (1.0 + 1e-9))
          << "epoch " << k;
    }
    const double n = static_cast<double>(s.imu_truth.size());
    const double filtered_rms = std::sqrt(filtered_sum / n), smoothed_rms = std::sqrt(smoothed_sum / n);
    EXPECT_LT(smoothed_rms, filtered_rms) << "seed " << seed;
    EXPECT_LT(smoothed_gap, filtered_gap) << "seed " << seed;
    std::printf("seed %llu: filter %.3f mm RMS, smoother %.3f mm; outage %.3f -> %.3f mm\n",
                static_cast<unsigned long long>(seed), filtered_rms * 1e3, smoothed_rms * 1e3,
                std::sqrt(filtered_gap / gap_count) * 1e3, std::sqrt(smoothed_gap / gap_count) * 1e3);
    for (std::size_t i = 0; i < result.tip_outcomes.size(); ++i) {
      EXPECT_EQ(result.tip_outcomes[i], UpdateOutcome::kAccepted) << "fix " << i;
    }
  }
}

// The smoother's last epoch is the filter's last epoch; with no measurements at all it equals the filter
// everywhere (nothing to smooth: the backward gain maps the prior back onto the posterior).
TEST(EskfRts, WithoutMeasurementsTheSmootherIsTheFilter) {
  ScenarioConfig config;
  config.duration_s = 1.0;
  config.outages = {{0.0, 10.0}};
  const Scenario s = make_scenario(config);
  const SmoothedRun result = smooth_stored_run(s.options, stored(s));
  for (std::size_t k = 0; k < result.smoothed.size(); ++k) {
    EXPECT_LT((result.smoothed[k].tip_position_n - result.filtered[k].tip_position_n).norm(), 1e-9) << k;
    EXPECT_LT((result.smoothed[k].tip_position_covariance - result.filtered[k].tip_position_covariance).norm(),
              1e-6 * result.filtered[k].tip_position_covariance.norm())
        << k;
  }
  EXPECT_THROW(smooth_stored_run(s.options, StoredRun{}), std::invalid_argument);
}

}  // namespace
}  // namespace tiptrack::fusion
