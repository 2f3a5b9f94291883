#pragma once
// Overlapping Allan deviation (IEEE Std 952 / 1293) of rate or specific-force samples, and the standard
// read-outs: white-noise density (ARW/VRW) at τ = 1 s, bias instability (min ADEV / 0.664), rate random walk.
//
// With θ_j = τ0 Σ_{i<j} y_i (cumulative sums, N+1 values) and cluster size m (τ = m τ0):
//   σ²(τ) = 1 / (2 τ² (N - 2m + 1)) Σ_{j=0}^{N-2m} (θ_{j+2m} - 2θ_{j+m} + θ_j)²,
// O(N) per τ. Cluster sizes are log-spaced (points_per_decade) and unique, 1 ≤ m ≤ (N-1)/2. The error bar
// is the usual σ/√(2(K - 1)) with K = floor(N/m) independent clusters.
#include <Eigen/Core>

#include <vector>

namespace tiptrack::imu {

struct AllanAxisReadout {
  double white_noise_density = 0.0;  ///< [u]/√Hz: the −½ line through ADEV near τ = 1 s, read at τ = 1 s
  double bias_instability = 0.0;     ///< B = min ADEV / 0.664 over τ with ≥ min_clusters clusters
  double bias_instability_tau = 0.0; ///< τ of that minimum, s
  bool rate_random_walk_resolved = false;
  double rate_random_walk = 0.0;     ///< K = ADEV·√(3/τ) on the +½ tail, [u]/√s (0 when not resolved)
  double rate_random_walk_tau = 0.0; ///< τ where K was read
};

struct AllanResult {
  Eigen::VectorXd tau;             ///< s
  Eigen::VectorXi cluster_size;    ///< m
  Eigen::VectorXi cluster_count;   ///< K = floor(N/m) independent clusters
  Eigen::MatrixXd adev;            ///< n_tau × k
  Eigen::MatrixXd adev_error;      ///< 1σ error bar, n_tau × k
  std::vector<AllanAxisReadout> readouts;  ///< one per column
};

/// Independent clusters needed at a τ for it to count in the bias-instability minimum: 20 clusters give an
/// ADEV scatter of ~16 %, so the minimum of the noisy tail is not dominated by scatter.
inline constexpr int kMinClustersForFloor = 20;

AllanResult overlapping_allan_deviation(const Eigen::Ref<const Eigen::MatrixXd>& samples, double sample_rate_hz,
                                        int points_per_decade = 10);

}  // namespace tiptrack::imu
