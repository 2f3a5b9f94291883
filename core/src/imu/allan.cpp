// Overlapping Allan deviation and read-outs. See allan.hpp.
#include "tiptrack/imu/allan.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace tiptrack::imu {
namespace {

std::vector<int> cluster_sizes(Eigen::Index samples, int points_per_decade) {
  std::vector<int> sizes;
  const double largest = std::floor((static_cast<double>(samples) - 1.0) / 2.0);
  for (int i = 0;; ++i) {
    const double m = std::round(std::pow(10.0, static_cast<double>(i) / points_per_decade));
    if (m > largest) break;
    if (sizes.empty() || static_cast<int>(m) != sizes.back()) sizes.push_back(static_cast<int>(m));
  }
  return sizes;
}

/// ADEV·τ^{-slope} averaged in log over the points with τ in [lo, hi]: the fitted line of given slope,
/// evaluated at τ = 1 s. Returns 0 if no point qualifies.
double line_at_one_second(const AllanResult& r, Eigen::Index column, double slope, double lo, double hi) {
  double sum = 0.0;
  int count = 0;
  for (Eigen::Index i = 0; i < r.tau.size(); ++i) {
    if (r.tau[i] < lo || r.tau[i] > hi || !(r.adev(i, column) > 0.0)) continue;
    sum += std::log(r.adev(i, column)) - slope * std::log(r.tau[i]);
    ++count;
  }
  return count > 0 ? std::exp(sum / count) : 0.0;
}

AllanAxisReadout read_out(const AllanResult& r, Eigen::Index column) {
  AllanAxisReadout out;
  const Eigen::Index n = r.tau.size();
  // White noise: a −½ line through the points within a factor 2 of τ = 1 s (fewer than needed at very
  // short records: then every τ ≤ 2 s), read at τ = 1 s: N = ADEV(1 s)·√(1 s).
  out.white_noise_density = line_at_one_second(r, column, -0.5, 0.5, 2.0);
  if (out.white_noise_density == 0.0) out.white_noise_density = line_at_one_second(r, column, -0.5, 0.0, 2.0);

  // Bias instability: the minimum over τ with enough independent clusters, divided by 0.664
  // (flicker floor σ = B √(2 ln 2 / π) = 0.664 B).
  Eigen::Index best = -1;
  for (Eigen::Index i = 0; i < n; ++i) {
    if (r.cluster_count[i] < kMinClustersForFloor && best >= 0) continue;
    if (best < 0 || r.adev(i, column) < r.adev(best, column)) best = i;
  }
  if (best >= 0) {
    out.bias_instability = r.adev(best, column) / 0.664;
    out.bias_instability_tau = r.tau[best];
  }

  // Rate random walk: on the tail beyond the minimum (τ ≥ 3 τ_min, ≥ 3 clusters), a least-squares log-log
  // slope ≥ 0.3 counts as a resolved +½ slope; K = ADEV·√(3/τ), geometric mean over the tail points.
  std::vector<Eigen::Index> tail;
  for (Eigen::Index i = best + 1; best >= 0 && i < n; ++i) {
    if (r.tau[i] >= 3.0 * r.tau[best] && r.cluster_count[i] >= 3) tail.push_back(i);
  }
  if (tail.size() >= 2) {
    double sx = 0, sy = 0, sxx = 0, sxy = 0;
    for (Eigen::Index i : tail) {
      const double x = std::log(r.tau[i]), y = std::log(r.adev(i, column));
      sx += x; sy += y; sxx += x * x; sxy += x * y;
    }
    const double count = static_cast<double>(tail.size());
    const double slope = (count * sxy - sx * sy) / (count * sxx - sx * sx);
    if (slope >= 0.3) {
      double log_k = 0.0;
      for (Eigen::Index i : tail) log_k += std::log(r.adev(i, column) * std::sqrt(3.0 / r.tau[i]));
      out.rate_random_walk_resolved = true;
      out.rate_random_walk = std::exp(log_k / count);
      out.rate_random_walk_tau = r.tau[tail.back()];
    }
  }
  return out;
}

}  // namespace

AllanResult overlapping_allan_deviation(const Eigen::Ref<const Eigen::MatrixXd>& samples, double sample_rate_hz,
                                        int points_per_decade) {
  const Eigen::Index n = samples.rows();
  const Eigen::Index k = samples.cols();
  if (!(sample_rate_hz > 0.0)) throw std::invalid_argument("Allan deviation: sample rate must be positive");
  if (points_per_decade < 1) throw std::invalid_argument("Allan deviation: points_per_decade must be >= 1");
  if (n < 3 || k < 1) throw std::invalid_argument("Allan deviation: need at least 3 samples and 1 column");
  const double tau0 = 1.0 / sample_rate_hz;
  const std::vector<int> sizes = cluster_sizes(n, points_per_decade);

  AllanResult r;
  const Eigen::Index count = static_cast<Eigen::Index>(sizes.size());
  r.tau.resize(count);
  r.cluster_size.resize(count);
  r.cluster_count.resize(count);
  r.adev.resize(count, k);
  r.adev_error.resize(count, k);
  for (Eigen::Index i = 0; i < count; ++i) {
    r.cluster_size[i] = sizes[i];
    r.tau[i] = sizes[i] * tau0;
    r.cluster_count[i] = static_cast<int>(n / sizes[i]);
  }

  Eigen::VectorXd theta(n + 1);  // θ_j = τ0 Σ_{i<j} y_i, the integrated signal
  for (Eigen::Index column = 0; column < k; ++column) {
    // Remove the mean first: ADEV is invariant to it and the cumulative sum keeps its precision.
    const double mean = samples.col(column).mean();
    theta[0] = 0.0;
    for (Eigen::Index j = 0; j < n; ++j) theta[j + 1] = theta[j] + (samples(j, column) - mean) * tau0;
    for (Eigen::Index i = 0; i < count; ++i) {
      const Eigen::Index m = sizes[i];
      const Eigen::Index terms = n - 2 * m + 1;
      double sum = 0.0;
      for (Eigen::Index j = 0; j < terms; ++j) {
        const double d = theta[j + 2 * m] - 2.0 * theta[j + m] + theta[j];
        sum += d * d;
      }
      const double tau = r.tau[i];
      const double adev = std::sqrt(sum / (2.0 * tau * tau * static_cast<double>(terms)));
      r.adev(i, column) = adev;
      r.adev_error(i, column) = adev / std::sqrt(2.0 * std::max<double>(1.0, r.cluster_count[i] - 1.0));
    }
  }
  r.readouts.reserve(static_cast<std::size_t>(k));
  for (Eigen::Index column = 0; column < k; ++column) r.readouts.push_back(read_out(r, column));
  return r;
}

}  // namespace tiptrack::imu
