// The thesis' modified EKF (§4.2) on synthesized runs against truth (scenario as test_thesis_ekf.cpp:
// 10 s, 3dm-gx1 calibrated, σ = 0.3 mm fixes at 16 fps unless stated). Figures measured with this build,
// seed 1, scored from t = 1 s; multi-seed tables in docs/fusion-thesis.md.
#include "test_thesis_ekf_scenario.hpp"

#include "tiptrack/fusion/modified_ekf.hpp"

#include <gtest/gtest.h>

namespace tiptrack::fusion {
namespace {

using thesis_testing::make_scenario;
using thesis_testing::run_filter;
using thesis_testing::ScenarioConfig;
using thesis_testing::settings_for;
using thesis_testing::kSigma;
using thesis_testing::kVisionRms;
using thesis_testing::planar;

std::unique_ptr<TipFilter> make(const std::string& name, const thesis_testing::Scenario& s,
                                const std::function<void(TipFilterSettings&)>& tweak = {}) {
  TipFilterSettings settings = settings_for(s);
  if (tweak) tweak(settings);
  return make_tip_filter(name, settings);
}

// Where the thesis' assumption holds — the change of position and velocity per IMU step is (nearly) constant
// over a frame interval: a smooth path (no tremor), exact increments, nearly exact fixes (1 µm) — the filter
// follows the truth. Measured: 0.012 mm RMS at 16 fps, 0.130 mm at 5 fps (the switch EKF, whose velocity
// chord lags, 0.071 / 0.790 mm on the same data).
TEST(ModifiedEkf, FollowsTheTruthWhereItsAssumptionsHold) {
  ScenarioConfig c = planar();
  c.tremor = false;
  c.imu_errors = false;
  c.vision_sigma_m = 1e-6;
  const thesis_testing::Scenario s16 = make_scenario(c);
  c.camera_fps = 5.0;
  const thesis_testing::Scenario s5 = make_scenario(c);
  EXPECT_LT(run_filter(*make("modified", s16), s16).tip_rms_m, 0.05e-3);
  EXPECT_LT(run_filter(*make("modified", s5), s5).tip_rms_m, 0.5e-3);
}

// With realistic noise the output — a sum of estimated changes, never compared with a vision position —
// wanders. Measured (16 fps, gx1): 26.7 mm RMS as written (Δr and Δv from frame differences), 3.22 mm with
// the position differences alone; SDINS alone 283 mm. Bounds: the thesis' form stays an order of magnitude
// better than the SDINS it corrects, the position-difference form within 10 σ√3.
TEST(ModifiedEkf, TracksWithTheVisionDifferencesButWanders) {
  const thesis_testing::Scenario s = make_scenario(planar());
  const double sdins = run_filter(*make("sdins-only", s), s).tip_rms_m;
  const double as_written = run_filter(*make("modified", s), s).tip_rms_m;
  const double position_only =
      run_filter(*make("modified", s, [](TipFilterSettings& t) { t.vision_velocity.enabled = false; }), s).tip_rms_m;
  EXPECT_LT(as_written, sdins / 5.0);
  EXPECT_LT(position_only, 10.0 * kVisionRms);
  EXPECT_LT(position_only, as_written);
}

// §4.2: "the effect of the gravitational force is removed in the state-space model". With the configured g
// off by 0.1 m/s² (≈ 10 mg), measured: modified 26.67 → 26.76 mm (+0.3 %), switch 0.535 → 1.43 mm (×2.7).
TEST(ModifiedEkf, IsInsensitiveToTheGravityValue) {
  const thesis_testing::Scenario s = make_scenario(planar());
  const auto wrong_gravity = [](TipFilterSettings& t) { t.strapdown.gravity_n.z() += 0.1; };
  const double modified = run_filter(*make("modified", s), s).tip_rms_m;
  const double modified_wrong = run_filter(*make("modified", s, wrong_gravity), s).tip_rms_m;
  const double thesis = run_filter(*make("switch", s), s).tip_rms_m;
  const double thesis_wrong = run_filter(*make("switch", s, wrong_gravity), s).tip_rms_m;
  EXPECT_LT(std::abs(modified_wrong - modified), 0.05 * modified);
  EXPECT_GT(thesis_wrong, 1.5 * thesis);
}

// §4.3: "the error in proposed EKF grows faster than the other methods" as the camera rate drops. Measured
// 16 → 5 fps: modified 26.7 → 85.6 mm (×3.2), switch 0.535 → 1.555 mm (×2.9); with the position differences
// alone 3.22 → 3.83 mm (×1.2) — over seeds the table in the docs.
TEST(ModifiedEkf, ErrorGrowsAsTheCameraRateDrops) {
  const thesis_testing::Scenario s16 = make_scenario(planar(16.0));
  const thesis_testing::Scenario s5 = make_scenario(planar(5.0));
  const double at16 = run_filter(*make("modified", s16), s16).tip_rms_m;
  const double at5 = run_filter(*make("modified", s5), s5).tip_rms_m;
  EXPECT_GT(at5, 2.0 * at16);
}

TEST(ModifiedEkf, FirstFrameGivesNoDifferenceAndAGatedOutlierIsDropped) {
  thesis_testing::Scenario s = make_scenario(planar());
  TipFilterSettings settings = settings_for(s);
  settings.vision_velocity.enabled = false;  // position differences: a consistent NIS (see test_thesis_ekf)
  settings.gate_nis_threshold = 16.27;       // χ²(3 dof), p = 0.999
  const auto filter = make_tip_filter("modified", settings);
  filter->reset(s.initial);
  EXPECT_EQ(filter->update_tip_position(s.frames[0]), UpdateOutcome::kIgnored);  // no difference yet
  s.frames[80].position_n += Vec3(0.02, 0.0, 0.0);
  const thesis_testing::RunResult r = run_filter(*filter, s);
  // The outlier, and not the frame after it (the outlier left the differences). The NIS of the position
  // differences is not χ² here (the output wanders), so the gate is loose: it catches 20 mm, not noise.
  EXPECT_EQ(r.rejected, 1);
}

TEST(ModifiedEkf, EstimateHasAttitudeButNoPositionCovariance) {
  const thesis_testing::Scenario s = make_scenario(planar());
  const auto filter = make("modified", s);
  filter->reset(s.initial);
  for (int i = 0; i < 10; ++i) filter->propagate(s.increments[i]);
  const TipEstimate e = filter->estimate();
  EXPECT_TRUE(e.valid);
  EXPECT_TRUE(e.tip_position_covariance.array().isNaN().all());
  EXPECT_TRUE(e.attitude_covariance.allFinite());
  EXPECT_GT(e.attitude_covariance.trace(), 0.0);
  EXPECT_STREQ(filter->name(), "modified");
}

TEST(ModifiedEkf, RejectsInvalidOptions) {
  ModifiedEkfOptions options;
  options.measurement_noise_factor = 0.0;
  EXPECT_THROW(ModifiedEkf{options}, std::invalid_argument);
  options = ModifiedEkfOptions{};
  options.filter.vision_velocity.max_baseline_s = 0.0;
  EXPECT_THROW(ModifiedEkf{options}, std::invalid_argument);
}

}  // namespace
}  // namespace tiptrack::fusion
