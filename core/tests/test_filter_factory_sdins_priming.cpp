// The sdins-only filter is primed from the increments before its start, as the ESKF and the thesis filters
// prime every navigator they build (sdins_only.hpp, "Priming").
#include "test_thesis_ekf_scenario.hpp"

#include "tiptrack/fusion/filter_factory.hpp"
#include "tiptrack/fusion/sdins_only.hpp"
#include "tiptrack/nav/tip_navigator.hpp"

#include <gtest/gtest.h>

namespace tiptrack::fusion {
namespace {

// A re-zero after 1 s of running: the new navigator is primed with the last increments, so that it equals a
// TipNavigator started there and primed with them by hand, and differs from an unprimed one.
TEST(FilterFactorySdinsPriming, ResetPrimesWithTheIncrementsBeforeTheStart) {
  thesis_testing::ScenarioConfig c;
  c.trajectory = "hand-3d";
  c.duration_s = 2.0;
  const thesis_testing::Scenario s = thesis_testing::make_scenario(c);
  const TipFilterSettings settings = thesis_testing::settings_for(s);
  const std::unique_ptr<TipFilter> made = make_tip_filter("sdins-only", settings);
  auto& filter = dynamic_cast<SdinsOnlyFilter&>(*made);
  filter.reset(s.initial);
  const std::size_t restart = 100;
  for (std::size_t k = 0; k < restart; ++k) filter.propagate(s.increments[k]);
  TipInitialState rezero = s.initial;
  rezero.t_ns = s.increments[restart - 1].t_ns;
  filter.reset(rezero);
  const int samples = settings.strapdown.samples;
  EXPECT_EQ(filter.primed_increments(), nav::kMaxPreviousIntervals);

  nav::TipNavigator primed = nav::TipNavigator::from_tip(rezero.t_ns, rezero.tip_position_n, rezero.tip_velocity_n,
                                                         rezero.q_nb, s.lever_arm_b, rezero.omega_b, settings.strapdown);
  nav::TipNavigator unprimed = primed;
  for (std::size_t k = restart - nav::kMaxPreviousIntervals; k < restart; ++k) primed.prime(s.increments[k]);
  for (std::size_t k = restart; k < s.increments.size(); ++k) {
    filter.propagate(s.increments[k]);
    primed.update(s.increments[k]);
    unprimed.update(s.increments[k]);
  }
  EXPECT_EQ(filter.estimate().tip_position_n, primed.tip().position);
  EXPECT_EQ(filter.estimate().q_nb.coeffs(), primed.imu_state().q_nb.coeffs());
  if (samples > 1) EXPECT_NE(filter.estimate().tip_position_n, unprimed.tip().position);
}

// Before the first start, prime() supplies the holder's increments; increments after the start are not used.
TEST(FilterFactorySdinsPriming, PrimeBeforeTheFirstStart) {
  thesis_testing::ScenarioConfig c;
  c.trajectory = "hand-3d";
  c.duration_s = 1.0;
  const thesis_testing::Scenario s = thesis_testing::make_scenario(c);
  SdinsOnlyFilter filter(sdins_only_options(thesis_testing::settings_for(s)));
  TipInitialState start = s.initial;
  start.t_ns = s.increments[2].t_ns;
  for (std::size_t k = 0; k < 4; ++k) filter.prime(s.increments[k]);  // the 4th ends after the start
  filter.reset(start);
  EXPECT_EQ(filter.primed_increments(), 3);
}

}  // namespace
}  // namespace tiptrack::fusion
