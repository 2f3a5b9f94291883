#pragma once
// Seeded sums of sinusoids, the building block of hand motion and physiological tremor:
//   s(t) = Σ_i A_i sin(2π f_i t + φ_i),   |s(t)| <= Σ_i A_i.
// Frequencies are drawn uniformly in [f_min, f_max], phases uniformly in [0, 2π). The amplitudes share a
// total A = Σ A_i, either with random weights (tremor) or with weights ∝ 1/f (hand motion: slow components
// carry the large excursions, which keeps accelerations physiological).
#include "tiptrack/sim/jet2.hpp"

#include <cmath>
#include <random>
#include <vector>

namespace tiptrack::sim {

struct SinusoidComponent {
  double amplitude = 0.0;
  double angular_frequency = 0.0;  ///< rad/s
  double phase = 0.0;              ///< rad
};

class SinusoidSum {
 public:
  enum class Weighting { kRandom, kInverseFrequency };

  SinusoidSum() = default;
  explicit SinusoidSum(std::vector<SinusoidComponent> components) : components_(std::move(components)) {}

  /// Draw `count` components from `rng` (deterministic for a given generator state).
  static SinusoidSum random(std::mt19937_64& rng, int count, double min_frequency_hz, double max_frequency_hz,
                            double total_amplitude, Weighting weighting) {
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    std::vector<SinusoidComponent> components(static_cast<std::size_t>(count > 0 ? count : 0));
    double weight_sum = 0.0;
    std::vector<double> weights(components.size());
    for (std::size_t i = 0; i < components.size(); ++i) {
      const double f = min_frequency_hz + (max_frequency_hz - min_frequency_hz) * unit(rng);
      components[i].angular_frequency = 2.0 * M_PI * f;
      components[i].phase = 2.0 * M_PI * unit(rng);
      weights[i] = weighting == Weighting::kInverseFrequency ? 1.0 / f : 0.5 + unit(rng);
      weight_sum += weights[i];
    }
    for (std::size_t i = 0; i < components.size(); ++i) {
      components[i].amplitude = total_amplitude * weights[i] / weight_sum;
    }
    return SinusoidSum(std::move(components));
  }

  template <class S>
  S operator()(const S& t) const {
    using std::sin;
    S sum(0.0);
    for (const SinusoidComponent& c : components_) sum += c.amplitude * sin(c.angular_frequency * t + c.phase);
    return sum;
  }

  const std::vector<SinusoidComponent>& components() const { return components_; }

 private:
  std::vector<SinusoidComponent> components_;
};

/// Three independent sums, one per axis.
struct SinusoidSum3 {
  SinusoidSum axis[3];

  static SinusoidSum3 random(std::mt19937_64& rng, int count, double min_frequency_hz, double max_frequency_hz,
                             double total_amplitude, SinusoidSum::Weighting weighting) {
    SinusoidSum3 out;
    for (SinusoidSum& s : out.axis) {
      s = SinusoidSum::random(rng, count, min_frequency_hz, max_frequency_hz, total_amplitude, weighting);
    }
    return out;
  }
};

}  // namespace tiptrack::sim
