#include "tiptrack/fusion/chi_square.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace tiptrack::fusion {

double regularized_lower_gamma(double a, double x) {
  if (!(a > 0.0) || !(x >= 0.0)) {
    throw std::invalid_argument("regularized_lower_gamma: needs a > 0 and x >= 0 (got a = " + std::to_string(a) +
                                ", x = " + std::to_string(x) + ")");
  }
  if (x == 0.0) return 0.0;
  const double log_prefactor = a * std::log(x) - x - std::lgamma(a);
  constexpr double kEpsilon = 1e-16;
  if (x < a + 1.0) {
    // Series: P = e^{-x} x^a / Γ(a+1) Σ x^n / ((a+1)…(a+n)).
    double term = 1.0 / a, sum = term, denominator = a;
    for (int n = 1; n < 100000; ++n) {
      denominator += 1.0;
      term *= x / denominator;
      sum += term;
      if (std::abs(term) < std::abs(sum) * kEpsilon) break;
    }
    return std::exp(log_prefactor) * sum;
  }
  // Continued fraction for Q (modified Lentz).
  constexpr double kTiny = 1e-300;
  double b = x + 1.0 - a, c = 1.0 / kTiny, d = 1.0 / b, h = d;
  for (int n = 1; n < 100000; ++n) {
    const double an = -n * (n - a);
    b += 2.0;
    d = an * d + b;
    if (std::abs(d) < kTiny) d = kTiny;
    c = b + an / c;
    if (std::abs(c) < kTiny) c = kTiny;
    d = 1.0 / d;
    const double delta = d * c;
    h *= delta;
    if (std::abs(delta - 1.0) < kEpsilon) break;
  }
  return 1.0 - std::exp(log_prefactor) * h;
}

double chi_square_cdf(double x, double dof) {
  if (!(dof > 0.0)) throw std::invalid_argument("chi_square_cdf: dof must be positive (got " + std::to_string(dof) + ")");
  if (x <= 0.0) return 0.0;
  return regularized_lower_gamma(0.5 * dof, 0.5 * x);
}

double chi_square_quantile(double probability, double dof) {
  if (!(probability > 0.0 && probability < 1.0)) {
    throw std::invalid_argument("chi_square_quantile: probability must be in (0, 1) (got " +
                                std::to_string(probability) + ")");
  }
  if (!(dof > 0.0)) {
    throw std::invalid_argument("chi_square_quantile: dof must be positive (got " + std::to_string(dof) + ")");
  }
  double low = 0.0, high = dof + 1.0;
  while (chi_square_cdf(high, dof) < probability) {
    low = high;
    high *= 2.0;
  }
  for (int i = 0; i < 200 && high - low > 1e-14 * high; ++i) {
    const double mid = 0.5 * (low + high);
    (chi_square_cdf(mid, dof) < probability ? low : high) = mid;
  }
  return 0.5 * (low + high);
}

}  // namespace tiptrack::fusion
