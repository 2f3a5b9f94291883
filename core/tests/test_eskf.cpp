// TipTrack's ESKF on short synthesized runs (eskf_test_scenario.hpp): consistency against the χ²
// distribution, bias and optional-block convergence, gating, delayed measurements. Tolerances come from the
// filter's own covariance or from the χ² distribution; the measured figures are quoted beside each test.
#include "eskf_test_scenario.hpp"
#include "tiptrack/fusion/chi_square.hpp"
#include "tiptrack/fusion/eskf.hpp"
#include "tiptrack/fusion/integrity_monitor.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace tiptrack::fusion {
namespace {

using testing::make_scenario;
using testing::navigation_error;
using testing::run_filter;
using testing::Scenario;
using testing::ScenarioConfig;

double tip_error(const Eskf& filter, const Scenario& s, std::int64_t epoch) {
  return (filter.estimate().tip_position_n - s.tip_truth(static_cast<std::size_t>(epoch))).norm();
}

// NEES of [δp, δv, φ] (9 dof) at check epochs 1 s apart (1 s … 10 s), over 6 seeds of 10 s hand-3d with
// 20 fps tip fixes: 60 samples, taken as independent (the filter's error correlation time with 20 fps
// fixes is ≈ 0.1–0.3 s). Their mean lies in the two-sided 99 % band of χ²_{60·9}/60.
// Also the NIS of the tip fixes: its mean over all fixes of the six runs inside the 99 % band for 3 dof
// (the fixes are independent given the filter's innovations). Measured: mean NEES 8.31 (band 7.65–10.47),
// mean NIS 2.99 over 1194 fixes (band 2.82–3.19).
TEST(EskfConsistency, NeesAndNisInsideChiSquareBandsOverSeeds) {
  double nees_sum = 0.0, nis_sum = 0.0;
  int nees_count = 0, nis_count = 0;
  for (std::uint64_t seed = 1; seed <= 6; ++seed) {
    ScenarioConfig config;
    config.seed = seed;
    const Scenario s = make_scenario(config);
    Eskf filter(s.options);
    run_filter(filter, s, 0, [&](const Eskf& f, std::int64_t epoch) {
      if (epoch >= 100 && epoch % 100 == 0) {
        const Eigen::Matrix<double, 9, 1> e = navigation_error(f, s.imu_truth[static_cast<std::size_t>(epoch)]);
        const Eigen::Matrix<double, 9, 9> p = f.covariance().topLeftCorner<9, 9>();
        nees_sum += e.dot(p.ldlt().solve(e));
        ++nees_count;
      }
    });
    EXPECT_EQ(filter.diagnostics().rejected_by_gate, 0);
    // NIS: rerun is not needed; the filter keeps the last one only, so collect through a second pass.
    Eskf again(s.options);
    std::int64_t accepted_before = 0;
    run_filter(again, s, 0, [&](const Eskf& f, std::int64_t) {
      if (f.diagnostics().accepted != accepted_before) {
        accepted_before = f.diagnostics().accepted;
        nis_sum += f.last_nis();
        ++nis_count;
      }
    });
  }
  const double nees_mean = nees_sum / nees_count;
  const double dof = 9.0 * nees_count;
  EXPECT_GT(nees_mean, chi_square_quantile(0.005, dof) / nees_count);
  EXPECT_LT(nees_mean, chi_square_quantile(0.995, dof) / nees_count);
  const double nis_mean = nis_sum / nis_count;
  EXPECT_GT(nis_mean, chi_square_quantile(0.005, 3.0 * nis_count) / nis_count);
  EXPECT_LT(nis_mean, chi_square_quantile(0.995, 3.0 * nis_count) / nis_count);
  RecordProperty("nees_mean", std::to_string(nees_mean));
  RecordProperty("nis_mean", std::to_string(nis_mean));
  std::printf("ESKF consistency: mean NEES %.3f (9 dof, %d samples), mean NIS %.3f (3 dof, %d fixes)\n", nees_mean,
              nees_count, nis_mean, nis_count);
}

// An uncalibrated unit: constant biases of 0.2 °/s and 5 mg per axis (the 3DM-GX1's turn-on spreads) on top
// of the drift, filter told σ_b = those spreads. After 15 s of hand-3d every bias component is within 3σ of
// the final estimate's σ, the error is below a quarter of the injected bias (gyro; accel: a tenth) and the
// σ has shrunk below a third of its initial value. Measured: gyro errors ≤ 0.045 °/s, accel ≤ 0.28 mg.
TEST(EskfConvergence, BiasEstimatesConverge) {
  ScenarioConfig config;
  config.duration_s = 15.0;
  config.seed = 3;
  const double gyro = 0.2 * M_PI / 180.0, accel = 5e-3 * kStandardGravity;
  config.extra_gyro_bias = Vec3(gyro, -gyro, gyro);
  config.extra_accel_bias = Vec3(-accel, accel, accel);
  Scenario s = make_scenario(config);
  s.options.initial.gyro_bias_sigma = gyro;
  s.options.initial.accel_bias_sigma = accel;
  Eskf filter(s.options);
  run_filter(filter, s, 0, [](const Eskf&, std::int64_t) {});
  const Vec3 gyro_error = s.gyro_bias.back() - filter.nominal().gyro_bias;
  const Vec3 accel_error = s.accel_bias.back() - filter.nominal().accel_bias;
  std::printf("bias errors: gyro %.4f °/s, accel %.3f mg\n", gyro_error.cwiseAbs().maxCoeff() * 180.0 / M_PI,
              accel_error.cwiseAbs().maxCoeff() / kStandardGravity * 1e3);
  for (int i = 0; i < 3; ++i) {
    const double gyro_sigma = std::sqrt(filter.covariance()(eskf_index::kGyroBias + i, eskf_index::kGyroBias + i));
    const double accel_sigma =
        std::sqrt(filter.covariance()(eskf_index::kAccelBias + i, eskf_index::kAccelBias + i));
    EXPECT_LT(std::abs(gyro_error[i]), 3.0 * gyro_sigma) << "gyro axis " << i;
    EXPECT_LT(std::abs(accel_error[i]), 3.0 * accel_sigma) << "accel axis " << i;
    EXPECT_LT(std::abs(gyro_error[i]), 0.25 * gyro) << "gyro axis " << i;
    EXPECT_LT(std::abs(accel_error[i]), 0.1 * accel) << "accel axis " << i;
    EXPECT_LT(gyro_sigma, gyro / 3.0) << "gyro axis " << i;
    EXPECT_LT(accel_sigma, accel / 3.0) << "accel axis " << i;
  }
}

// A gross outlier (a fix 5 mm off, ≈ 15σ) is rejected by the χ² gate and leaves the tip where it was (the
// epoch's estimate moves by less than 0.05 mm); with the gate off the same fix is accepted and pulls the tip
// by more than 1 mm.
TEST(EskfGating, RejectsAnInjectedOutlier) {
  ScenarioConfig config;
  config.duration_s = 4.0;
  Scenario s = make_scenario(config);
  const std::size_t bad = 40;
  s.tips[bad].position_n += Vec3(5e-3, 0.0, 0.0);
  auto run = [&](double gate_probability, double* jump) {
    EskfOptions options = s.options;
    options.gate_probability = gate_probability;
    Eskf filter(options);
    filter.reset(s.initial);
    const double h = 1.0 / config.imu_rate_hz;
    std::size_t next = 0;
    UpdateOutcome outcome = UpdateOutcome::kIgnored;
    for (std::size_t k = 1; k <= s.measured.size(); ++k) {
      filter.propagate(s.measured[k - 1]);
      while (next < s.tips.size() && std::llround(ns_to_seconds(s.tips[next].t_ns) / h) <= static_cast<long long>(k)) {
        const Vec3 before = filter.estimate().tip_position_n;
        const UpdateOutcome o = filter.update_tip_position(s.tips[next]);
        if (next == bad) {
          outcome = o;
          *jump = (filter.estimate().tip_position_n - before).norm();
        } else {
          EXPECT_EQ(o, UpdateOutcome::kAccepted) << "fix " << next;
        }
        ++next;
      }
    }
    return outcome;
  };
  double jump_gated = 0.0, jump_ungated = 0.0;
  EXPECT_EQ(run(0.9999, &jump_gated), UpdateOutcome::kRejectedByGate);
  EXPECT_EQ(run(1.0, &jump_ungated), UpdateOutcome::kAccepted);
  EXPECT_EQ(jump_gated, 0.0);
  EXPECT_GT(jump_ungated, 1e-3);
}

/// Deliver each tip fix `tip_delay` epochs after its nearest epoch and each shaft direction `shaft_delay`
/// epochs after it (shafts first when both fall due at one epoch); only what falls due within the run.
void deliver_late(Eskf& filter, const Scenario& s, int tip_delay, int shaft_delay) {
  filter.reset(s.initial);
  const double h = 1.0 / s.config.imu_rate_hz;
  std::size_t next_tip = 0, next_shaft = 0;
  auto due = [&](std::int64_t t_ns, int delay) { return std::llround(ns_to_seconds(t_ns) / h) + delay; };
  for (std::size_t k = 1; k <= s.measured.size(); ++k) {
    filter.propagate(s.measured[k - 1]);
    const auto epoch = static_cast<long long>(k);
    while (next_shaft < s.shafts.size() && due(s.shafts[next_shaft].t_ns, shaft_delay) <= epoch) {
      filter.update_shaft_direction(s.shafts[next_shaft++]);
    }
    while (next_tip < s.tips.size() && due(s.tips[next_tip].t_ns, tip_delay) <= epoch) {
      filter.update_tip_position(s.tips[next_tip++]);
    }
  }
}

// Every fix delivered 7 epochs (70 ms) late and the shaft directions 3 epochs late (so that the streams
// arrive out of order: a fix's shaft comes before the fix), against the same measurements delivered at
// their epochs: the history/replay gives the same estimate and covariance. Measured: identical to rounding
// (≤ 1e-15 m; the replay rebuilds the same navigator state and applies the same updates in the same order).
TEST(EskfDelay, DelayedMeasurementsGiveTheOnTimeResult) {
  ScenarioConfig config;
  config.duration_s = 5.0;
  config.shaft = true;
  const Scenario s = make_scenario(config);
  Eskf late(s.options);
  deliver_late(late, s, 7, 3);
  // The on-time run gets exactly what the late one received by its end.
  Scenario delivered = s;
  const double h = 1.0 / config.imu_rate_hz;
  const auto last = static_cast<long long>(s.measured.size());
  while (std::llround(ns_to_seconds(delivered.tips.back().t_ns) / h) + 7 > last) delivered.tips.pop_back();
  while (std::llround(ns_to_seconds(delivered.shafts.back().t_ns) / h) + 3 > last) delivered.shafts.pop_back();
  Eskf on_time(s.options);
  deliver_late(on_time, delivered, 0, 0);
  EXPECT_GT(late.diagnostics().replayed_epochs, 500);
  EXPECT_EQ(on_time.diagnostics().replayed_epochs, 0);
  EXPECT_EQ(late.diagnostics().stale_measurements, 0);
  EXPECT_EQ(late.diagnostics().accepted, on_time.diagnostics().accepted);
  const TipEstimate a = late.estimate(), b = on_time.estimate();
  EXPECT_LT((a.tip_position_n - b.tip_position_n).norm(), 1e-12);
  EXPECT_LT(rotation_angle_between(a.q_nb, b.q_nb), 1e-12);
  EXPECT_LT((a.tip_position_covariance - b.tip_position_covariance).norm(), 1e-9 * b.tip_position_covariance.norm());
  EXPECT_LT((late.nominal().gyro_bias - on_time.nominal().gyro_bias).norm(), 1e-12);
  // The same late delivery with snapshots every 4th epoch replays from further back, same result.
  EskfOptions strided = s.options;
  strided.snapshot_stride = 4;
  Eskf sparse(strided);
  deliver_late(sparse, s, 7, 3);
  EXPECT_LT((sparse.estimate().tip_position_n - b.tip_position_n).norm(), 1e-12);
  EXPECT_GT(sparse.diagnostics().replayed_epochs, late.diagnostics().replayed_epochs);
}

// A fix older than the history is not used.
TEST(EskfDelay, MeasurementOlderThanTheHistoryIsIgnored) {
  ScenarioConfig config;
  config.duration_s = 2.0;
  const Scenario s = make_scenario(config);
  Eskf filter(s.options);
  filter.reset(s.initial);
  for (const ImuIncrement& increment : s.measured) filter.propagate(increment);
  EXPECT_EQ(filter.update_tip_position(s.tips.front()), UpdateOutcome::kIgnored);
  EXPECT_EQ(filter.diagnostics().stale_measurements, 1);
  TipPositionMeasurement future = s.tips.back();
  future.t_ns = seconds_to_ns(config.duration_s + 0.5);
  EXPECT_EQ(filter.update_tip_position(future), UpdateOutcome::kIgnored);
  EXPECT_EQ(filter.diagnostics().future_measurements, 1);
}

// Optional blocks: a camera clock 4 ms behind the IMU's and a lever arm 2 mm off along x, both estimated
// (initial σ 5 ms and 3 mm): after 10 s each is within 3σ of the truth and known to better than a quarter of
// its initial error. Measured: time offset error 0.026 ms (σ 0.040 ms), lever arm error 0.22 mm.
TEST(EskfBlocks, TimeOffsetAndLeverArmAreEstimated) {
  ScenarioConfig config;
  config.duration_s = 10.0;
  config.seed = 4;
  config.camera_time_offset_s = 4e-3;
  config.lever_arm_b = Vec3(0.002, 0.0, 0.15);
  Scenario s = make_scenario(config);
  s.options.blocks.time_offset = true;
  s.options.blocks.lever_arm = true;
  s.options.initial.time_offset_sigma_s = 5e-3;
  s.options.initial.lever_arm_sigma_m = 3e-3;
  Eskf filter(s.options);
  run_filter(filter, s, 0, [](const Eskf&, std::int64_t) {});
  const EskfLayout& layout = filter.layout();
  const double offset_error = config.camera_time_offset_s - filter.nominal().time_offset_s;
  const double offset_sigma = std::sqrt(filter.covariance()(layout.time_offset, layout.time_offset));
  EXPECT_LT(std::abs(offset_error), 3.0 * offset_sigma);
  EXPECT_LT(std::abs(offset_error), 1e-3);
  const Vec3 lever_error = config.lever_arm_b - filter.nominal().lever_arm_b;
  for (int i = 0; i < 3; ++i) {
    const double sigma = std::sqrt(filter.covariance()(layout.lever_arm + i, layout.lever_arm + i));
    EXPECT_LT(std::abs(lever_error[i]), 3.0 * sigma) << "axis " << i;
  }
  EXPECT_LT(lever_error.norm(), 0.5e-3);
  std::printf("time offset error %.3f ms (σ %.3f ms), lever arm error %.3f mm\n", offset_error * 1e3,
              offset_sigma * 1e3, lever_error.norm() * 1e3);
}

// Scale-factor blocks on an uncalibrated unit (the 3DM-GX1's drawn scale factors, 0.5 % 1σ, and turn-on
// biases, not corrected): with the blocks the tip error over the last 5 s of a 15 s run is smaller than
// without them, and the final gyro scale estimate is within 3σ (+ 0.1 %) of the drawn values on every axis.
// Measured: 0.285 mm with the scale states, 3.68 mm without.
TEST(EskfBlocks, ScaleFactorsOfAnUncalibratedUnit) {
  ScenarioConfig config;
  config.duration_s = 15.0;
  config.seed = 6;
  config.deterministic_errors = true;
  config.calibrated = false;
  Scenario s = make_scenario(config);
  const imu::ImuSpec spec = imu::load_imu_spec(testing::spec_path("3dm-gx1"));
  s.options.initial.gyro_bias_sigma = spec.gyro.turn_on_bias_sigma;
  s.options.initial.accel_bias_sigma = spec.accel.turn_on_bias_sigma;
  s.options.initial.gyro_scale_sigma = spec.gyro.scale_factor_sigma;
  s.options.initial.accel_scale_sigma = spec.accel.scale_factor_sigma;
  auto rms_last = [&](const EskfOptions& options, Eskf* out) {
    Eskf filter(options);
    double sum = 0.0;
    int count = 0;
    run_filter(filter, s, 0, [&](const Eskf& f, std::int64_t epoch) {
      if (epoch > 1000) {
        sum += std::pow(tip_error(f, s, epoch), 2);
        ++count;
      }
    });
    if (out) *out = filter;
    return std::sqrt(sum / count);
  };
  EskfOptions with = s.options;
  with.blocks.gyro_scale = with.blocks.accel_scale = true;
  Eskf estimated(with);
  const double rms_with = rms_last(with, &estimated);
  const double rms_without = rms_last(s.options, nullptr);
  EXPECT_LT(rms_with, rms_without);
  const imu::ImuParameters drawn = imu::draw_imu_parameters(spec, config.seed + 100);
  for (int i = 0; i < 3; ++i) {
    const int index = estimated.layout().gyro_scale + i;
    const double sigma = std::sqrt(estimated.covariance()(index, index));
    EXPECT_LT(std::abs(drawn.gyro.scale_factor[i] - estimated.nominal().gyro_scale[i]), 3.0 * sigma + 1e-3)
        << "axis " << i;
  }
  std::printf("uncalibrated unit, tip RMS over 10–15 s: %.3f mm with scale states, %.3f mm without\n",
              rms_with * 1e3, rms_without * 1e3);
}

// Shaft directions make the attitude observable directly: with them the final attitude σ (largest axis)
// is smaller than with tip fixes alone, and the attitude error stays within 3σ.
TEST(EskfShaft, ShaftDirectionsTightenTheAttitude) {
  ScenarioConfig config;
  config.duration_s = 5.0;
  config.shaft = true;
  const Scenario s = make_scenario(config);
  Eskf with(s.options), without(s.options);
  run_filter(with, s, 0, [](const Eskf&, std::int64_t) {});
  run_filter(without, s, 0, [](const Eskf&, std::int64_t) {}, false);
  auto largest = [](const Mat3& m) { return IntegrityMonitor::bound(m, 1.0); };
  EXPECT_LT(largest(with.attitude_covariance()), 0.8 * largest(without.attitude_covariance()));
  const double error = rotation_angle_between(with.nominal().imu.q_nb, s.imu_truth.back().q_nb);
  EXPECT_LT(error, 3.0 * largest(with.attitude_covariance()) * std::sqrt(3.0));
}

TEST(EskfOptionsValidation, RejectsInvalidOptions) {
  EskfOptions options;
  options.noise.gyro_white = -1.0;
  EXPECT_THROW(Eskf{options}, std::invalid_argument);
  options = EskfOptions{};
  options.strapdown.prefilter.enabled = true;
  EXPECT_THROW(Eskf{options}, std::invalid_argument);
  options = EskfOptions{};
  options.snapshot_stride = 0;
  EXPECT_THROW(Eskf{options}, std::invalid_argument);
  Eskf filter{EskfOptions{}};
  EXPECT_THROW(filter.propagate(ImuIncrement{}), std::logic_error);
}

}  // namespace
}  // namespace tiptrack::fusion
