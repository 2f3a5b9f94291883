// The reference estimators (vision-only, sdins-only) and the filter factory.
#include "test_thesis_ekf_scenario.hpp"

#include "tiptrack/fusion/filter_factory.hpp"
#include "tiptrack/fusion/sdins_only.hpp"
#include "tiptrack/fusion/vision_only.hpp"
#include "tiptrack/nav/tip_navigator.hpp"

#include <gtest/gtest.h>

#include <string>

namespace tiptrack::fusion {
namespace {

TEST(SdinsOnly, IsTheTipNavigatorFromTheInitialState) {
  thesis_testing::ScenarioConfig c;
  c.trajectory = "hand-3d";
  c.duration_s = 3.0;
  const thesis_testing::Scenario s = thesis_testing::make_scenario(c);
  SdinsOnlyFilter filter(sdins_only_options(thesis_testing::settings_for(s)));
  filter.reset(s.initial);
  nav::TipNavigator navigator = nav::TipNavigator::from_tip(s.initial.t_ns, s.initial.tip_position_n,
                                                            s.initial.tip_velocity_n, s.initial.q_nb, s.lever_arm_b,
                                                            s.initial.omega_b);
  std::size_t frame = 0;
  for (const ImuIncrement& inc : s.increments) {
    filter.propagate(inc);
    navigator.update(inc);
    while (frame < s.frames.size() && s.frames[frame].t_ns <= inc.t_ns) {
      EXPECT_EQ(filter.update_tip_position(s.frames[frame++]), UpdateOutcome::kIgnored);
    }
  }
  const TipEstimate e = filter.estimate();
  EXPECT_EQ(e.tip_position_n, navigator.tip().position);
  EXPECT_EQ(e.tip_velocity_n, navigator.tip().velocity);
  EXPECT_EQ(e.q_nb.coeffs(), navigator.imu_state().q_nb.coeffs());
  EXPECT_EQ(e.t_ns, s.increments.back().t_ns);
  EXPECT_TRUE(e.valid);
  EXPECT_TRUE(e.tip_position_covariance.array().isNaN().all());
}

TipPositionMeasurement fix(double t_s, const Vec3& p, double sigma) {
  TipPositionMeasurement m;
  m.t_ns = seconds_to_ns(t_s);
  m.position_n = p;
  m.covariance = sigma * sigma * Mat3::Identity();
  return m;
}

ImuIncrement tick(double t_s) {
  ImuIncrement inc;
  inc.t_ns = seconds_to_ns(t_s);
  inc.dt = 0.01;
  return inc;
}

TEST(VisionOnly, HoldsTheLastFixAtTheImuRate) {
  VisionOnlyFilter filter;
  TipInitialState initial;
  initial.q_nb = quat_from_euler(0.1, 0.2, 0.3);
  filter.reset(initial);
  filter.propagate(tick(0.01));
  EXPECT_FALSE(filter.estimate().valid);  // no fix yet
  EXPECT_EQ(filter.update_tip_position(fix(0.0, Vec3(1, 2, 3), 1e-3)), UpdateOutcome::kAccepted);
  filter.propagate(tick(0.02));
  TipEstimate e = filter.estimate();
  EXPECT_TRUE(e.valid);
  EXPECT_EQ(e.tip_position_n, Vec3(1, 2, 3));
  EXPECT_EQ(e.tip_velocity_n, Vec3::Zero());
  EXPECT_EQ(e.t_ns, seconds_to_ns(0.02));
  EXPECT_EQ(e.q_nb.coeffs(), initial.q_nb.coeffs());  // one marker: no attitude
  EXPECT_TRUE(e.attitude_covariance.array().isNaN().all());
  EXPECT_NEAR(e.tip_position_covariance(0, 0), 1e-6, 1e-18);
  filter.update_tip_position(fix(0.1, Vec3(1.1, 2, 3), 1e-3));
  filter.propagate(tick(0.15));
  e = filter.estimate();
  EXPECT_EQ(e.tip_position_n, Vec3(1.1, 2, 3));
  EXPECT_NEAR((e.tip_velocity_n - Vec3(1.0, 0, 0)).norm(), 0.0, 1e-12);  // chord, eq. 4.4
}

TEST(VisionOnly, ConstantVelocityModelExtrapolatesTheChord) {
  VisionOnlyOptions options;
  options.model = VisionOnlyModel::kConstantVelocity;
  VisionOnlyFilter filter(options);
  filter.reset(TipInitialState{});
  filter.update_tip_position(fix(0.0, Vec3(0, 0, 0), 1e-3));
  filter.update_tip_position(fix(0.1, Vec3(0.1, 0, 0), 1e-3));
  filter.propagate(tick(0.15));
  const TipEstimate e = filter.estimate();
  EXPECT_NEAR((e.tip_position_n - Vec3(0.15, 0, 0)).norm(), 0.0, 1e-12);
  // (1 + τ)² S_l + τ² S_{l−1}, τ = 0.5.
  EXPECT_NEAR(e.tip_position_covariance(1, 1), (2.25 + 0.25) * 1e-6, 1e-15);
  // No chord across a gap longer than max_baseline_s: back to holding.
  filter.update_tip_position(fix(1.0, Vec3(0.2, 0, 0), 1e-3));
  filter.propagate(tick(1.1));
  EXPECT_EQ(filter.estimate().tip_position_n, Vec3(0.2, 0, 0));
  EXPECT_THROW(VisionOnlyFilter(VisionOnlyOptions{VisionOnlyModel::kHold, 0.0}), std::invalid_argument);
}

// Measured, planar path, 16 fps, σ = 0.3 mm: hold 1.995 mm RMS — the motion since the last fix (the tip moves
// at ≈ 50 mm/s, a frame interval is 62.5 ms) plus the fix noise; the constant-velocity model is smaller.
TEST(VisionOnly, HoldErrorIsTheMotionBetweenFrames) {
  thesis_testing::ScenarioConfig c;
  c.trajectory = "planar-path";
  const thesis_testing::Scenario s = thesis_testing::make_scenario(c);
  TipFilterSettings settings = thesis_testing::settings_for(s);
  const double hold = thesis_testing::run_filter(*make_tip_filter("vision-only", settings), s).tip_rms_m;
  settings.vision_only.model = VisionOnlyModel::kConstantVelocity;
  const double extrapolated = thesis_testing::run_filter(*make_tip_filter("vision-only", settings), s).tip_rms_m;
  // Expected hold error: RMS over the scored samples of |p(t) − p(t_l)| (plus the fix noise).
  double sum = 0.0;
  int count = 0;
  std::size_t frame = 0;
  for (std::size_t i = 0; i < s.increments.size(); ++i) {
    while (frame + 1 < s.frames.size() && s.frames[frame + 1].t_ns <= s.increments[i].t_ns) ++frame;
    if (ns_to_seconds(s.increments[i].t_ns) < 1.0) continue;
    sum += (s.truth[i].position - s.frame_truth[frame]).squaredNorm();
    ++count;
  }
  const double expected = std::sqrt(sum / count + 3.0 * c.vision_sigma_m * c.vision_sigma_m);
  EXPECT_NEAR(hold, expected, 0.05 * expected);
  EXPECT_LT(extrapolated, hold);
}

TEST(FilterFactory, BuildsTheBuiltInsByName) {
  thesis_testing::ScenarioConfig c;
  c.duration_s = 1.0;
  const thesis_testing::Scenario s = thesis_testing::make_scenario(c);
  const TipFilterSettings settings = thesis_testing::settings_for(s);
  const TipFilterFactory factory;
  EXPECT_EQ(factory.names(), builtin_tip_filter_names());
  for (const std::string& name : builtin_tip_filter_names()) {
    const auto filter = factory.make(name, settings);
    ASSERT_NE(filter, nullptr);
    EXPECT_EQ(std::string(filter->name()), name);
  }
  try {
    factory.make("kalman", settings);
    FAIL() << "an unknown name is refused";
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what()).find("unknown filter 'kalman'"), std::string::npos);
    EXPECT_NE(std::string(error.what()).find("sdins-only"), std::string::npos);
  }
}

TEST(FilterFactory, TakesExtensionsAndNeedsTheImuNoise) {
  TipFilterFactory factory;
  factory.add("custom", [](const TipFilterSettings& s) {  // an extension: any TipFilter
    return std::make_unique<SdinsOnlyFilter>(sdins_only_options(s));
  });
  EXPECT_TRUE(factory.has("custom"));
  EXPECT_EQ(factory.names().back(), "custom");
  EXPECT_NE(factory.make("custom", TipFilterSettings{}), nullptr);
  EXPECT_THROW(factory.add("", [](const TipFilterSettings& s) { return std::make_unique<SdinsOnlyFilter>(sdins_only_options(s)); }),
               std::invalid_argument);
  EXPECT_THROW(factory.add("x", TipFilterMaker{}), std::invalid_argument);
  // The EKFs need the IMU noise; the message names the field.
  try {
    factory.make("switch", TipFilterSettings{});
    FAIL() << "imu_noise unset";
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what()).find("imu_noise.gyro.white_noise_density"), std::string::npos);
  }
}

TEST(FilterFactory, FoldsTheBiasIntoTheThesisNoise) {
  imu::ImuNoiseDensities n;
  n.gyro.white_noise_density = 1e-3;
  n.gyro.bias_instability_sigma = 2e-3;
  n.accel.white_noise_density = 4e-3;
  n.accel.bias_instability_sigma = 3e-3;
  ThesisNoiseInflation inflation;
  inflation.bias_horizon_s = 4.0;
  const ThesisNoise t = thesis_noise_from_imu(n, inflation);
  EXPECT_NEAR(t.gyro_density, std::sqrt(1e-6 + 4e-6 * 4.0), 1e-15);
  EXPECT_NEAR(t.accel_density, std::sqrt(16e-6 + 9e-6 * 4.0), 1e-15);
  inflation.bias_horizon_s = 0.0;
  EXPECT_NEAR(thesis_noise_from_imu(n, inflation).gyro_density, 1e-3, 1e-18);
  inflation.extra_gyro_bias_sigma = -1.0;
  EXPECT_THROW(thesis_noise_from_imu(n, inflation), std::invalid_argument);
}

}  // namespace
}  // namespace tiptrack::fusion
