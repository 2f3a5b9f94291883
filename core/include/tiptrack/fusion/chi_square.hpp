#pragma once
// The χ² distribution for innovation gating and consistency bands (NIS, NEES).
//
// CDF: F(x; k) = P(k/2, x/2), the regularized lower incomplete gamma function, evaluated by its series for
// x < a + 1 and by the Lentz continued fraction of the upper function Q = 1 − P otherwise (both converge
// fast there; Numerical Recipes §6.2). The quantile inverts the CDF by bisection on a bracket grown from
// the mean k (60 halvings of the bracket give double precision for the gates and bands used here).
namespace tiptrack::fusion {

/// P(a, x) for a > 0, x ≥ 0. Throws std::invalid_argument otherwise.
double regularized_lower_gamma(double a, double x);

/// F(x; dof) = Pr[χ²_dof ≤ x]. Throws std::invalid_argument for dof ≤ 0.
double chi_square_cdf(double x, double dof);

/// x with Pr[χ²_dof ≤ x] = probability, for 0 < probability < 1. Throws std::invalid_argument otherwise.
double chi_square_quantile(double probability, double dof);

}  // namespace tiptrack::fusion
