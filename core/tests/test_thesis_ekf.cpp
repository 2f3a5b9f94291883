// The thesis' EKF of §4.1 in its switch and continuous modes (§4.3) on synthesized runs against truth:
// 10 s, 3dm-gx1 calibrated unit at 100 Hz, tip fixes = truth + N(0, σ² I), σ = 0.3 mm, at 16 fps (the
// thesis' best rate). The vision noise alone is σ√3 = 0.52 mm RMS (3-D); tolerances are multiples of it.
// Figures measured with this build (Release, x86-64), seed 1, 10 s, scored from t = 1 s, are quoted
// beside each test; docs/fusion-thesis.md has the multi-seed tables.
#include "test_thesis_ekf_scenario.hpp"

#include "tiptrack/fusion/thesis_ekf.hpp"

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

ScenarioConfig hand(double fps = 16.0) {
  ScenarioConfig c = planar(fps);
  c.trajectory = "hand-3d";
  return c;
}

std::unique_ptr<TipFilter> make(const std::string& name, const thesis_testing::Scenario& s,
                                const std::function<void(TipFilterSettings&)>& tweak = {}) {
  TipFilterSettings settings = settings_for(s);
  if (tweak) tweak(settings);
  return make_tip_filter(name, settings);
}

// Measured: switch 0.535 mm, continuous 0.552 mm (vision-only hold 1.995 mm); NEES 4.1 / 3.2.
TEST(ThesisEkf, BothModesTrackThePlanarPathAtTheVisionNoise) {
  const thesis_testing::Scenario s = make_scenario(planar());
  EXPECT_NEAR(thesis_testing::frame_rms_m(s), kVisionRms, 0.15 * kVisionRms);  // the scenario's own noise
  const double vision_only = run_filter(*make("vision-only", s), s).tip_rms_m;
  for (const char* name : {"switch", "continuous"}) {
    const thesis_testing::RunResult r = run_filter(*make(name, s), s);
    EXPECT_LT(r.tip_rms_m, 1.25 * kVisionRms) << name;
    EXPECT_LT(r.tip_rms_m, vision_only / 3.0) << name;
    EXPECT_LT(r.tip_max_m, 5.0 * kVisionRms) << name;
    // The covariance is roughly consistent (3-dof NEES, expected 3): the bias folded into the noise keeps
    // the thesis' bias-free model from trusting the SDINS too much.
    EXPECT_GT(r.nees_mean, 1.0) << name;
    EXPECT_LT(r.nees_mean, 9.0) << name;
  }
}

// Measured, position-only (eq. 4.4's velocity off), ideal IMU: switch 0.437 mm = 0.84 σ√3. With the thesis'
// velocity (chord of two frames, taken at the newer one) and the gx1: 1.605 mm (vision-only 10.9 mm): the
// chord lags the tip by half a frame interval, which on this fast motion (≈ 1 m/s, 10 m/s²) is a bias
// larger than its noise.
TEST(ThesisEkf, SwitchBeatsRawVisionOnHandMotion) {
  ScenarioConfig ideal = hand();
  ideal.imu_errors = false;
  const thesis_testing::Scenario s = make_scenario(ideal);
  const auto position_only = [](TipFilterSettings& t) { t.vision_velocity.enabled = false; };
  EXPECT_LT(run_filter(*make("switch", s, position_only), s).tip_rms_m, kVisionRms);
  const thesis_testing::Scenario gx1 = make_scenario(hand());
  const double vision_only = run_filter(*make("vision-only", gx1), gx1).tip_rms_m;
  const double as_written = run_filter(*make("switch", gx1), gx1).tip_rms_m;
  EXPECT_LT(as_written, vision_only / 4.0);
  EXPECT_LT(as_written, 6.0 * kVisionRms);
}

// §4.3: "the camera path is traced smoothly by applying continuous EKF … The position resulting from switch
// EKF is crinkly due to the drift position in the SDINS and the wrinkles are amplified by decreasing the
// measurement rate". Roughness = RMS second difference of the error over one IMU step. Measured (16 fps):
// switch 251 µm, continuous 83 µm; at 5 fps switch 711 µm.
TEST(ThesisEkf, ContinuousIsSmoothSwitchIsCrinklyAndMoreSoAtLowRates) {
  const thesis_testing::Scenario s16 = make_scenario(planar(16.0));
  const thesis_testing::Scenario s5 = make_scenario(planar(5.0));
  const double switch16 = run_filter(*make("switch", s16), s16).roughness_m;
  const double continuous16 = run_filter(*make("continuous", s16), s16).roughness_m;
  const double switch5 = run_filter(*make("switch", s5), s5).roughness_m;
  EXPECT_LT(continuous16, 0.5 * switch16);
  EXPECT_GT(switch5, 2.0 * switch16);
}

// §4.3, Table 8: the error grows as the camera rate drops (16 → 5 fps). Measured: switch 0.535 → 1.555 mm,
// continuous 0.552 → 2.527 mm. (Against truth the thesis' ranking does not hold: continuous is not better
// than switch at low rates — docs/fusion-thesis.md.)
TEST(ThesisEkf, ErrorGrowsAsTheCameraRateDrops) {
  const thesis_testing::Scenario s16 = make_scenario(planar(16.0));
  const thesis_testing::Scenario s5 = make_scenario(planar(5.0));
  for (const char* name : {"switch", "continuous"}) {
    const double at16 = run_filter(*make(name, s16), s16).tip_rms_m;
    const double at5 = run_filter(*make(name, s5), s5).tip_rms_m;
    EXPECT_GT(at5, 1.5 * at16) << name;
    EXPECT_LT(at5, 10.0 * kVisionRms) << name;
  }
}

// The thesis' continuous mode has no equation; read literally (the held frame with its per-frame noise S at
// every IMU step) it counts one frame T_v/T_i times and the filter becomes overconfident. Measured NEES:
// continuous-time reading 3.2, literal 16.3 (16 fps).
TEST(ThesisEkf, HeldFrameWithItsOwnNoiseAtEveryStepIsOverconfident) {
  const thesis_testing::Scenario s = make_scenario(planar());
  const double nees_spread = run_filter(*make("continuous", s), s).nees_mean;
  const double nees_literal =
      run_filter(*make("continuous", s, [](TipFilterSettings& t) { t.continuous_noise = ContinuousNoise::kFrameNoise; }), s)
          .nees_mean;
  EXPECT_LT(nees_spread, 9.0);
  EXPECT_GT(nees_literal, 2.0 * nees_spread);
}

// The state r is the TIP (eq. 2.50) and the lever arm enters through a of eq. 2.23: a tool pivoting about its
// tip (cone, ±20°, 0.5 Hz) with an ideal IMU and no camera keeps the filter's tip at the pivot (measured max
// 0.008 mm over 3 s, both filters); with the lever arm set to zero the filters integrate the IMU point's
// specific force as if it were the tip's and leave (measured max 494 mm).
TEST(ThesisEkf, StateIsTheTipAndTheLeverArmEntersThroughEquation223) {
  ScenarioConfig c;
  c.trajectory = "pivot-cone";
  c.duration_s = 3.0;
  c.imu_errors = false;
  thesis_testing::Scenario s = make_scenario(c);
  s.frames.clear();
  for (const char* name : {"switch", "modified"}) {
    const thesis_testing::RunResult right = run_filter(*make(name, s), s, 0.0);
    EXPECT_LT(right.tip_max_m, 0.02e-3) << name;
    const thesis_testing::RunResult wrong =
        run_filter(*make(name, s, [](TipFilterSettings& t) { t.lever_arm_b = Vec3::Zero(); }), s, 0.0);
    EXPECT_GT(wrong.tip_max_m, 10e-3) << name;
  }
}

// eq. 4.12 as printed (first-order mean) also tracks, a little worse than the exact mechanization.
// Measured: switch 0.578 mm (0.535 exact), continuous 0.593 mm.
TEST(ThesisEkf, FirstOrderPropagationOfEq412Tracks) {
  const thesis_testing::Scenario s = make_scenario(planar());
  for (const char* name : {"switch", "continuous"}) {
    const auto first_order = [](TipFilterSettings& t) { t.thesis_propagation = ThesisPropagation::kFirstOrder; };
    EXPECT_LT(run_filter(*make(name, s, first_order), s).tip_rms_m, 1.4 * kVisionRms) << name;
  }
}

// Frames fall between IMU epochs (62.5 ms vs 10 ms). Referring the prediction to the frame's time matters
// most for continuous mode, which re-uses a frame for a whole interval. Measured: continuous 0.552 mm
// aligned, 1.636 mm not; switch 0.535 / 0.582 mm.
TEST(ThesisEkf, MeasurementTimeAlignment) {
  const thesis_testing::Scenario s = make_scenario(planar());
  const auto unaligned = [](TipFilterSettings& t) { t.align_measurement_time = false; };
  const double aligned = run_filter(*make("continuous", s), s).tip_rms_m;
  const double not_aligned = run_filter(*make("continuous", s, unaligned), s).tip_rms_m;
  EXPECT_LT(aligned, 0.6 * not_aligned);
  EXPECT_LT(run_filter(*make("switch", s), s).tip_rms_m, run_filter(*make("switch", s, unaligned), s).tip_rms_m);
}

// With eq. 4.4's velocity the innovations are not χ²-distributed (the chord's lag is a bias: the 6-dof gate
// at p = 0.999 rejects 19 of the 161 frames of this run, the outlier included), so the gate is shown on positions alone, where the NIS is
// consistent: only the outlier is rejected, and it does not start the next chord.
TEST(ThesisEkf, OptionalGateRejectsAnOutlierFrame) {
  thesis_testing::Scenario s = make_scenario(planar());
  s.frames[80].position_n += Vec3(0.02, 0.0, 0.0);  // 20 mm off at t = 5 s
  const auto gated = [](TipFilterSettings& t) {
    t.vision_velocity.enabled = false;
    t.gate_nis_threshold = 16.27;  // χ²(3 dof), p = 0.999
  };
  const auto ungated = [](TipFilterSettings& t) { t.vision_velocity.enabled = false; };
  const thesis_testing::RunResult with_gate = run_filter(*make("switch", s, gated), s);
  const thesis_testing::RunResult without = run_filter(*make("switch", s, ungated), s);
  EXPECT_EQ(with_gate.rejected, 1);
  EXPECT_EQ(without.rejected, 0);
  EXPECT_LT(with_gate.tip_max_m, 0.5 * without.tip_max_m);
}

TEST(ThesisEkf, RejectsInvalidOptions) {
  ThesisEkfOptions options;
  options.filter.noise.accel_density = 0.0;
  EXPECT_THROW(ThesisEkf{options}, std::invalid_argument);
  options = ThesisEkfOptions{};
  options.continuous_hold_limit_s = -1.0;
  EXPECT_THROW(ThesisEkf{options}, std::invalid_argument);
  options = ThesisEkfOptions{};
  options.filter.strapdown.samples = 9;
  EXPECT_THROW(ThesisEkf{options}, std::invalid_argument);
}

}  // namespace
}  // namespace tiptrack::fusion
