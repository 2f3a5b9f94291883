// The ESKF's linearised model (eskf_model.hpp) against finite differences of the real mechanization and
// measurement functions, the χ² helpers, the covariance kernels against dense products.
#include "eskf_test_scenario.hpp"
#include "tiptrack/fusion/chi_square.hpp"
#include "tiptrack/fusion/eskf_covariance.hpp"
#include "tiptrack/fusion/eskf_model.hpp"

#include <gtest/gtest.h>

namespace tiptrack::fusion {
namespace {

using testing::make_scenario;
using testing::Scenario;
using testing::ScenarioConfig;

TEST(ChiSquare, QuantilesMatchTables) {
  // Tables (Abramowitz & Stegun 26.8): χ²₃(0.95) = 7.8147, χ²₂(0.999) = 13.8155, χ²₁₀₀(0.975) = 129.561.
  EXPECT_NEAR(chi_square_quantile(0.95, 3), 7.81473, 1e-4);
  EXPECT_NEAR(chi_square_quantile(0.999, 2), -2.0 * std::log(0.001), 1e-9);
  EXPECT_NEAR(chi_square_quantile(0.975, 100), 129.561, 1e-3);
  EXPECT_NEAR(chi_square_cdf(chi_square_quantile(0.3, 7.5), 7.5), 0.3, 1e-12);
  EXPECT_THROW(chi_square_quantile(1.0, 3), std::invalid_argument);
}

/// A nominal state partway into a hand-3d run (with non-zero biases and scale estimates).
struct Linearisation {
  Scenario scenario;
  EskfNominal nominal;
  EskfLayout layout;
};

Linearisation linearisation() {
  ScenarioConfig config;
  config.duration_s = 2.0;
  Linearisation l{make_scenario(config), {}, {}};
  EskfBlocks blocks;
  blocks.gyro_scale = blocks.accel_scale = blocks.time_offset = blocks.lever_arm = true;
  l.layout = EskfLayout::from(blocks);
  const KinematicState& imu = l.scenario.imu_truth[100];
  l.nominal.imu.t_ns = seconds_to_ns(1.0);
  l.nominal.imu.position = imu.position;
  l.nominal.imu.velocity = imu.velocity;
  l.nominal.imu.q_nb = imu.q_nb;
  l.nominal.gyro_bias = Vec3(1e-3, -2e-3, 5e-4);
  l.nominal.accel_bias = Vec3(0.02, -0.01, 0.03);
  l.nominal.gyro_scale = Vec3(2e-3, -1e-3, 3e-3);
  l.nominal.accel_scale = Vec3(-2e-3, 1e-3, 2e-3);
  l.nominal.lever_arm_b = Vec3(0.001, -0.002, 0.151);
  l.nominal.omega_b = imu.omega_b;
  return l;
}

ImuIncrement corrected(const ImuIncrement& in, const EskfNominal& n) {
  ImuIncrement out = in;
  out.delta_theta = (in.delta_theta - n.gyro_bias * in.dt).cwiseQuotient(Vec3::Ones() + n.gyro_scale);
  out.delta_velocity = (in.delta_velocity - n.accel_bias * in.dt).cwiseQuotient(Vec3::Ones() + n.accel_scale);
  return out;
}

// Φ over M = 10 steps (the product of the per-step blocks) against the mechanization run from a perturbed
// state. Measured worst relative column error 0.8 % (first-order discretisation, O(h·|F|) per step
// that averages out over the product); a wrong sign or a missing block is a 100 % error.
TEST(EskfModel, TransitionMatchesPerturbedMechanization) {
  const Linearisation l = linearisation();
  const int n = l.layout.dimension;
  constexpr int kSteps = 10;
  const EskfNoise noise;  // no decay: random-walk biases
  auto run = [&](const EskfNominal& start, EskfMatrix* phi_product) {
    nav::TipNavigator navigator(start.imu, start.lever_arm_b, start.omega_b);
    EskfNominal state = start;
    if (phi_product) phi_product->setIdentity();
    for (int k = 0; k < kSteps; ++k) {
      navigator.update(corrected(l.scenario.measured[100 + k], state));
      state.imu = navigator.imu_state();
      if (phi_product) {
        const EskfTransition t = eskf_transition(navigator.strapdown().last_step(), state, noise);
        *phi_product = (dense_transition(t, l.layout) * *phi_product).eval();
      }
    }
    return state;
  };
  EskfMatrix phi;
  const EskfNominal reference = run(l.nominal, &phi);
  EskfVector scale = EskfVector::Ones();
  scale.segment<3>(0).setConstant(1e-3);   // m
  scale.segment<3>(3).setConstant(1e-3);   // m/s
  scale.segment<3>(6).setConstant(1e-4);   // rad
  scale.segment<3>(9).setConstant(1e-3);   // rad/s
  scale.segment<3>(12).setConstant(1e-2);  // m/s²
  scale.segment<6>(15).setConstant(1e-3);  // scale factors
  scale[21] = 1e-3;
  scale.segment<3>(22).setConstant(1e-3);
  double worst = 0.0;
  for (int i = 0; i < n; ++i) {
    EskfVector delta = EskfVector::Zero();
    delta[i] = scale[i];
    EskfNominal perturbed = l.nominal;
    inject_error(perturbed, delta, l.layout);
    const EskfVector measured = error_between(run(perturbed, nullptr), reference, l.layout);
    const EskfVector predicted = phi * delta;
    const double norm = predicted.head(n).norm();
    const double relative = (measured - predicted).head(n).norm() / norm;
    worst = std::max(worst, relative);
    EXPECT_LT(relative, 0.02) << "column " << i << "\npredicted " << predicted.head(n).transpose()
                              << "\nmeasured  " << measured.head(n).transpose();
  }
  RecordProperty("worst_relative_column_error", std::to_string(worst));
  std::printf("Φ over %d steps: worst relative column error %.4f\n", kSteps, worst);
}

// H of the tip-position and shaft-direction measurements against central differences of the prediction
// (ẑ = z − y for a fixed z). The bias and scale columns act through ω (ω = ω̂ − D(δb + diag(ω̂)δs)).
TEST(EskfModel, MeasurementJacobiansMatchFiniteDifferences) {
  Linearisation l = linearisation();
  l.nominal.tip_acceleration_n = Vec3(0.3, -0.2, 0.5);
  const int n = l.layout.dimension;
  const Vec3 z = l.nominal.tip_position() + Vec3(1e-4, 2e-4, -1e-4);
  const Vec3 d = (l.nominal.imu.q_nb * Vec3(0.01, 0.0, -1.0)).normalized();
  const Vec3 axis(0.0, 0.0, -1.0);
  const double delta_s = 0.004;
  auto perturbed = [&](int i, double eps) {
    EskfVector delta = EskfVector::Zero();
    delta[i] = eps;
    EskfNominal x = l.nominal;
    inject_error(x, delta, l.layout);
    const Mat3 gain = Vec3(1.0 / (1.0 + l.nominal.gyro_scale.x()), 1.0 / (1.0 + l.nominal.gyro_scale.y()),
                           1.0 / (1.0 + l.nominal.gyro_scale.z()))
                          .asDiagonal();
    x.omega_b -= gain * (delta.segment<3>(eskf_index::kGyroBias) +
                         l.nominal.omega_b.cwiseProduct(delta.segment<3>(l.layout.gyro_scale)));
    return x;
  };
  const auto tip = tip_position_measurement(l.nominal, l.layout, z, Mat3::Identity(), delta_s);
  const auto shaft = shaft_direction_measurement(l.nominal, l.layout, axis, d, Mat3::Identity(), delta_s);
  // Δ = t_m + t̂_d − t_k moves with the time-offset estimate.
  auto delta_of = [&](const EskfNominal& x) { return delta_s + x.time_offset_s - l.nominal.time_offset_s; };
  for (int i = 0; i < n; ++i) {
    const double eps = 1e-6;
    const EskfNominal xp = perturbed(i, eps), xm = perturbed(i, -eps);
    const auto plus = tip_position_measurement(xp, l.layout, z, Mat3::Identity(), delta_of(xp));
    const auto minus = tip_position_measurement(xm, l.layout, z, Mat3::Identity(), delta_of(xm));
    const Vec3 numeric = -(plus.residual - minus.residual) / (2.0 * eps);
    EXPECT_LT((numeric - tip.jacobian.col(i)).norm(), 1e-6 * std::max(1.0, numeric.norm())) << "tip column " << i;
    // The shaft residual is expressed in the prediction's tangent basis, which moves with the state; compare
    // in 3-D: ẑ(x ⊕ δ) − ẑ(x) projected on the (fixed) basis of x.
    auto predicted = [&](const EskfNominal& x) {
      const Vec3 u = axis;
      return Vec3((x.imu.q_nb * (u + delta_of(x) * x.omega_b.cross(u))).normalized());
    };
    const Vec3 numeric_shaft = (predicted(xp) - predicted(xm)) / (2.0 * eps);
    const Vec3 zhat = predicted(l.nominal);
    const Vec3 helper = std::abs(zhat.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
    const Vec3 e1 = zhat.cross(helper).normalized(), e2 = zhat.cross(e1);
    const Eigen::Vector2d projected(e1.dot(numeric_shaft), e2.dot(numeric_shaft));
    EXPECT_LT((projected - shaft.jacobian.col(i)).norm(), 1e-6) << "shaft column " << i;
  }
}

// The structured propagation equals the dense Φ P Φᵀ + Q; the Joseph update equals (I − KH)P(I − KH)ᵀ + KRKᵀ.
TEST(EskfCovariance, StructuredKernelsEqualDenseProducts) {
  const Linearisation l = linearisation();
  const int n = l.layout.dimension;
  EskfMatrix p = EskfMatrix::Zero();
  {
    std::mt19937_64 rng(5);
    std::normal_distribution<double> normal;
    Eigen::MatrixXd a(n, n);
    for (int i = 0; i < n * n; ++i) a.data()[i] = normal(rng);
    p.topLeftCorner(n, n) = a * a.transpose() * 1e-4 + Eigen::MatrixXd::Identity(n, n) * 1e-6;
  }
  nav::TipNavigator navigator(l.nominal.imu, l.nominal.lever_arm_b, l.nominal.omega_b);
  navigator.update(corrected(l.scenario.measured[100], l.nominal));
  EskfNoise noise;
  noise.gyro_white = 1e-3;
  noise.accel_white = 4e-3;
  noise.gyro_bias_drift = 1e-5;
  noise.accel_bias_drift = 1e-4;
  noise.bias_model = BiasModel::kGaussMarkov;
  noise.gyro_bias_correlation_time_s = 100.0;
  noise.accel_bias_correlation_time_s = 50.0;
  noise.time_offset_drift = 1e-5;
  const EskfTransition t = eskf_transition(navigator.strapdown().last_step(), l.nominal, noise);
  const EskfProcessNoise q = eskf_process_noise(0.01, noise);
  const Eigen::MatrixXd phi = dense_transition(t, l.layout).topLeftCorner(n, n);
  const Eigen::MatrixXd dense = phi * p.topLeftCorner(n, n) * phi.transpose() +
                                Eigen::MatrixXd(dense_process_noise(q, l.layout).topLeftCorner(n, n));
  EskfMatrix structured = p;
  propagate_covariance(structured, t, q, l.layout);
  EXPECT_LT((structured.topLeftCorner(n, n) - dense).norm(), 1e-12 * dense.norm());

  const auto m = tip_position_measurement(l.nominal, l.layout, l.nominal.tip_position() + Vec3(1e-3, 0, 0),
                                          Mat3::Identity() * 1e-8, 0.002);
  const Eigen::MatrixXd h = m.jacobian.leftCols(n);
  const Eigen::MatrixXd pn = p.topLeftCorner(n, n);
  const Eigen::MatrixXd k = pn * h.transpose() * (h * pn * h.transpose() + m.noise).inverse();
  const Eigen::MatrixXd i_kh = Eigen::MatrixXd::Identity(n, n) - k * h;
  const Eigen::MatrixXd joseph = i_kh * pn * i_kh.transpose() + k * m.noise * k.transpose();
  EskfMatrix updated = p;
  const EskfVector dx = joseph_update(updated, m, n);
  EXPECT_LT((updated.topLeftCorner(n, n) - joseph).norm(), 1e-10 * joseph.norm());
  EXPECT_LT((dx.head(n) - k * m.residual).norm(), 1e-10 * (k * m.residual).norm());
  const Eigen::MatrixXd s = h * pn * h.transpose() + m.noise;
  EXPECT_NEAR(innovation_nis(p, m, n), m.residual.dot(s.inverse() * m.residual), 1e-9);
}

}  // namespace
}  // namespace tiptrack::fusion
