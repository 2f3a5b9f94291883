// Overlapping Allan deviation: agreement with the defining sum, and read-outs on synthetic processes.
#include "tiptrack/imu/allan.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

using namespace tiptrack::imu;

namespace {

/// ADEV straight from the definition: averages of clusters, overlapping, O(N·m).
double naive_adev(const Eigen::VectorXd& y, int m, double tau0) {
  const Eigen::Index n = y.size();
  double sum = 0.0;
  int terms = 0;
  for (Eigen::Index j = 0; j + 2 * m <= n; ++j) {
    const double a = y.segment(j, m).mean(), b = y.segment(j + m, m).mean();
    sum += (b - a) * (b - a);
    ++terms;
  }
  (void)tau0;
  return std::sqrt(sum / (2.0 * terms));
}

}  // namespace

TEST(Allan, MatchesTheDefinition) {
  std::mt19937_64 rng(1);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd y(1000, 2);
  for (int i = 0; i < y.rows(); ++i) y(i, 0) = normal(rng) + 1e3, y(i, 1) = 0.01 * i + normal(rng);
  const AllanResult r = overlapping_allan_deviation(y, 50.0, 10);
  ASSERT_GT(r.tau.size(), 10);
  for (Eigen::Index i = 0; i < r.tau.size(); ++i) {
    EXPECT_NEAR(r.tau[i], r.cluster_size[i] / 50.0, 1e-15);
    EXPECT_EQ(r.cluster_count[i], 1000 / r.cluster_size[i]);
    for (int c = 0; c < 2; ++c) {
      EXPECT_NEAR(r.adev(i, c), naive_adev(y.col(c), r.cluster_size[i], 0.02), 1e-9 * r.adev(i, c));
    }
  }
  EXPECT_EQ(r.cluster_size[0], 1);
  EXPECT_LE(2 * r.cluster_size[r.tau.size() - 1], 999);
}

TEST(Allan, WhiteNoiseDensityAndNoRandomWalk) {
  // White rate noise of density N at 100 Hz: per-sample σ = N √fs. 200 s of data; ADEV(1 s) then has
  // 200 independent clusters: relative error ≈ 1/√(2·199) = 5 %, the fit over 0.5–2 s averages that down.
  const double fs = 100.0, density = 1e-3;
  std::mt19937_64 rng(3);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd y(20000, 3);
  for (int i = 0; i < y.rows(); ++i)
    for (int c = 0; c < 3; ++c) y(i, c) = density * std::sqrt(fs) * normal(rng);
  const AllanResult r = overlapping_allan_deviation(y, fs);
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(r.readouts[c].white_noise_density / density, 1.0, 0.1) << c;
    EXPECT_FALSE(r.readouts[c].rate_random_walk_resolved) << c;
  }
}

TEST(Allan, RateRandomWalkIsResolvedAndRecovered) {
  // A pure rate random walk K (b_k = b_{k-1} + K √dt ν) plus weak white noise: ADEV = K √(τ/3) at long τ.
  const double fs = 10.0, k_rrw = 1e-3, density = 1e-2;  // crossover at τ = √3·N/K ≈ 17 s
  std::mt19937_64 rng(5);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd y(100000, 1);
  double walk = 0.0;
  for (int i = 0; i < y.rows(); ++i) {
    walk += k_rrw * std::sqrt(1.0 / fs) * normal(rng);
    y(i, 0) = walk + density * std::sqrt(fs) * normal(rng);
  }
  const AllanResult r = overlapping_allan_deviation(y, fs);
  ASSERT_TRUE(r.readouts[0].rate_random_walk_resolved);
  // Long-τ ADEV of a single realisation scatters by tens of percent: a factor of 2 still fails a wrong
  // √3 or a missing √τ.
  EXPECT_GT(r.readouts[0].rate_random_walk / k_rrw, 0.5);
  EXPECT_LT(r.readouts[0].rate_random_walk / k_rrw, 2.0);
  EXPECT_NEAR(r.readouts[0].white_noise_density / density, 1.0, 0.25);
}

TEST(Allan, RejectsBadInput) {
  Eigen::MatrixXd y = Eigen::MatrixXd::Zero(2, 1);
  EXPECT_THROW(overlapping_allan_deviation(y, 100.0), std::invalid_argument);
  Eigen::MatrixXd z = Eigen::MatrixXd::Zero(10, 1);
  EXPECT_THROW(overlapping_allan_deviation(z, 0.0), std::invalid_argument);
}
