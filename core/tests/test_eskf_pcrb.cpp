// The posterior Cramér–Rao bound (pcrb.hpp): its recursion against the literal Tichavský information form,
// and as a bound on the achieved error.
#include "eskf_test_scenario.hpp"
#include "tiptrack/fusion/eskf_covariance.hpp"
#include "tiptrack/fusion/pcrb.hpp"

#include <gtest/gtest.h>

namespace tiptrack::fusion {
namespace {

using testing::make_scenario;
using testing::run_filter;
using testing::Scenario;
using testing::ScenarioConfig;

PcrbTruth truth_of(const Scenario& s) {
  PcrbTruth truth;
  truth.increments = s.exact;
  truth.imu = s.imu_truth;
  return truth;
}

// Tichavský's J_{k+1} = D22 − D21 (J_k + D11)⁻¹ D12 with D11 = ΦᵀQ⁻¹Φ, D12 = −ΦᵀQ⁻¹, D22 = Q⁻¹ + HᵀR⁻¹H,
// run literally on the 15-state model for 0.5 s (Q is invertible there), equals the covariance-form bound
// that posterior_cramer_rao_bound propagates. Both in information scale, relative difference of J⁻¹'s tip block.
TEST(EskfPcrb, CovarianceFormEqualsTichavskyRecursion) {
  ScenarioConfig config;
  config.duration_s = 0.5;
  const Scenario s = make_scenario(config);
  const PcrbResult bound = posterior_cramer_rao_bound(s.options, s.initial, truth_of(s), s.tips, {});

  Eskf start(s.options);
  TipInitialState at_truth = s.initial;
  at_truth.q_nb = s.imu_truth[0].q_nb;
  at_truth.tip_position_n = s.tip_truth(0);
  start.reset(at_truth);
  const EskfLayout layout = start.layout();
  constexpr int n = kEskfCoreStates;
  using Matrix = Eigen::Matrix<double, n, n>;
  // Work in scaled coordinates x̃ = D⁻¹ x (D = the initial sigmas) so that J is well conditioned.
  const Eigen::Matrix<double, n, 1> d = start.covariance().topLeftCorner<n, n>().diagonal().cwiseSqrt();
  const Matrix scale = d.asDiagonal(), unscale = d.cwiseInverse().asDiagonal();
  Matrix j = (unscale * start.covariance().topLeftCorner<n, n>() * unscale).inverse();
  const double h = 1.0 / config.imu_rate_hz;
  std::size_t next = 0;
  for (std::size_t k = 1; k < s.imu_truth.size(); ++k) {
    const ImuIncrement& inc = s.exact[k - 1];
    nav::StrapdownStep step;
    step.dt = inc.dt;
    step.delta_theta = inc.delta_theta;
    step.delta_velocity = inc.delta_velocity;
    step.c_previous = s.imu_truth[k - 1].q_nb.toRotationMatrix();
    step.c_current = s.imu_truth[k].q_nb.toRotationMatrix();
    EskfNominal at;
    at.imu.position = s.imu_truth[k].position;
    at.imu.velocity = s.imu_truth[k].velocity;
    at.imu.q_nb = s.imu_truth[k].q_nb;
    at.omega_b = s.imu_truth[k].omega_b;
    const Matrix phi = unscale * dense_transition(eskf_transition(step, at, s.options.noise), layout)
                                     .topLeftCorner<n, n>() * scale;
    const Matrix q = unscale * dense_process_noise(eskf_process_noise(inc.dt, s.options.noise), layout)
                                   .topLeftCorner<n, n>() * unscale;
    const Matrix q_inv = q.inverse();
    const Matrix d11 = phi.transpose() * q_inv * phi, d12 = -phi.transpose() * q_inv;
    Matrix d22 = q_inv;
    while (next < s.tips.size() && std::llround(ns_to_seconds(s.tips[next].t_ns) / h) == static_cast<long long>(k)) {
      const double delta = ns_to_seconds(s.tips[next].t_ns) - static_cast<double>(k) * h;
      at.tip_acceleration_n = s.imu_truth[k].acceleration;  // only enters through Δ² terms, not H
      const auto m = tip_position_measurement(at, layout, Vec3::Zero(), s.tips[next].covariance, delta);
      const Eigen::Matrix<double, 3, n> hm = m.jacobian.leftCols<n>() * scale;
      d22 += hm.transpose() * m.noise.inverse() * hm;
      ++next;
    }
    j = d22 - d12.transpose() * (j + d11).inverse() * d12;
  }
  const Matrix bound_15 = scale * j.inverse() * scale;
  EskfNominal final_state;
  final_state.imu.q_nb = s.imu_truth.back().q_nb;
  const Eigen::Matrix<double, 3, n> t = tip_position_jacobian(final_state, layout).leftCols<n>();
  const Mat3 tichavsky_tip = t * bound_15 * t.transpose();
  EXPECT_LT((tichavsky_tip - bound.tip_position.back()).norm(), 1e-5 * bound.tip_position.back().norm());
}

// Over 5 seeds of 8 s hand-3d at 20 fps, the mean squared tip error of the ESKF is at least the mean PCRB
// (trace) less the sampling spread of the MSE (3 standard errors, from the 1 s-spaced, independent check
// epochs), and the efficiency RMS/√PCRB is below 1.5 (the bound is not vacuous). Measured: MSE 0.0433 mm², bound 0.0461 mm², efficiency 0.97.
TEST(EskfPcrb, BoundIsBelowTheAchievedErrorAndTight) {
  double mse_sum = 0.0, bound_sum = 0.0;
  std::vector<double> checks;
  int count = 0;
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    ScenarioConfig config;
    config.duration_s = 8.0;
    config.seed = seed;
    const Scenario s = make_scenario(config);
    const PcrbResult bound = posterior_cramer_rao_bound(s.options, s.initial, truth_of(s), s.tips, {});
    Eskf filter(s.options);
    run_filter(filter, s, 0, [&](const Eskf& f, std::int64_t epoch) {
      if (epoch < 100) return;
      const auto k = static_cast<std::size_t>(epoch);
      const double e2 = (f.estimate().tip_position_n - s.tip_truth(k)).squaredNorm();
      mse_sum += e2;
      bound_sum += bound.tip_position[k].trace();
      ++count;
      if (epoch % 100 == 0) checks.push_back(e2);
    });
  }
  const double mse = mse_sum / count, pcrb = bound_sum / count;
  double spread = 0.0;
  for (double c : checks) spread += (c - mse) * (c - mse);
  const double standard_error = std::sqrt(spread / (checks.size() - 1) / checks.size());
  EXPECT_GE(mse + 3.0 * standard_error, pcrb);
  const double efficiency = std::sqrt(mse / pcrb);
  EXPECT_LT(efficiency, 1.5);
  std::printf("PCRB: mean tip MSE %.4g mm², mean bound %.4g mm², efficiency %.3f\n", mse * 1e6, pcrb * 1e6,
              efficiency);
  std::vector<Mat3> bounds(3, Mat3::Identity() * 1e-8);
  EXPECT_NEAR(pcrb_efficiency(std::sqrt(3e-8), bounds), 1.0, 1e-12);
}


// Delayed delivery (pcrb.hpp, "Delayed measurements"): delivery at the exposure epoch is the on-time bound
// exactly; a latency of d epochs leaves the bound at epoch k equal to the on-time bound's epoch k − d state
// propagated, i.e. never below the on-time bound, equal to it once the fix is in and no other is pending,
// and above it while one is pending; a delivery after the run's end leaves only the prior propagated.
TEST(EskfPcrb, DelayedDeliveryBoundsTheReplayingFilter) {
  ScenarioConfig config;
  config.duration_s = 2.0;
  const Scenario s = make_scenario(config);
  const PcrbTruth truth = truth_of(s);
  const PcrbResult on_time = posterior_cramer_rao_bound(s.options, s.initial, truth, s.tips, {});
  const double h = 1.0 / config.imu_rate_hz;
  auto epoch_of = [&](const TipPositionMeasurement& m) {
    return static_cast<std::int64_t>(std::llround(ns_to_seconds(m.t_ns) / h));
  };
  PcrbDelivery at_exposure, late, never;
  for (const TipPositionMeasurement& m : s.tips) {
    at_exposure.tip_epoch.push_back(epoch_of(m));
    late.tip_epoch.push_back(epoch_of(m) + 3);
    never.tip_epoch.push_back(static_cast<std::int64_t>(truth.imu.size()) + 10);
  }
  const PcrbResult same = posterior_cramer_rao_bound(s.options, s.initial, truth, s.tips, {}, at_exposure);
  const PcrbResult delayed = posterior_cramer_rao_bound(s.options, s.initial, truth, s.tips, {}, late);
  const PcrbResult none = posterior_cramer_rao_bound(s.options, s.initial, truth, s.tips, {}, never);
  const PcrbResult no_fixes = posterior_cramer_rao_bound(s.options, s.initial, truth, {}, {});
  ASSERT_EQ(same.tip_position.size(), on_time.tip_position.size());
  int above = 0;
  for (std::size_t k = 0; k < on_time.tip_position.size(); ++k) {
    const double reference = on_time.tip_position[k].trace();
    EXPECT_NEAR(same.tip_position[k].trace(), reference, 1e-12 * reference) << "epoch " << k;
    EXPECT_GE(delayed.tip_position[k].trace(), reference * (1 - 1e-9)) << "epoch " << k;
    EXPECT_NEAR(none.tip_position[k].trace(), no_fixes.tip_position[k].trace(),
                1e-9 * no_fixes.tip_position[k].trace()) << "epoch " << k;
    if (delayed.tip_position[k].trace() > 1.01 * reference) ++above;
  }
  // Three of every five epochs between 50 ms fixes have the newest one pending.
  const double pending_share = static_cast<double>(above) / on_time.tip_position.size();
  EXPECT_GT(pending_share, 0.4);
  EXPECT_LT(pending_share, 0.8);
  PcrbDelivery wrong;
  wrong.tip_epoch.assign(s.tips.size() + 1, 0);
  EXPECT_THROW(posterior_cramer_rao_bound(s.options, s.initial, truth, s.tips, {}, wrong), std::invalid_argument);
}

}  // namespace
}  // namespace tiptrack::fusion
