#pragma once
// Jet2: a second-order forward-mode dual number (value, first and second derivative with respect to one
// independent variable, here time). Writing a trajectory once as a template on its scalar and evaluating it
// on Jet2::variable(t) yields position, velocity and acceleration (and q, q̇, q̈) exactly, to rounding, with
// no finite differences.
//
// Propagation rules (f a scalar function, x a jet with components x, x', x''):
//   f(x)   = ( f(x),  f'(x)·x',  f''(x)·x'² + f'(x)·x'' )                         (chain rule, twice)
//   a·b    = ( ab,    a'b + ab',  a''b + 2a'b' + ab'' )                              (Leibniz)
//   1/b    = f(b) with f' = −1/b², f'' = 2/b³
//   atan2(y, x): θ' = (x y' − y x')/r², θ'' = (x y'' − y x'')/r² − 2 (x y' − y x')(x x' + y y')/r⁴, r² = x² + y²
#include <cmath>

namespace tiptrack::sim {

struct Jet2 {
  double v = 0.0;   ///< value
  double d = 0.0;   ///< first derivative
  double dd = 0.0;  ///< second derivative

  constexpr Jet2() = default;
  constexpr Jet2(double value) : v(value) {}  // NOLINT: constants promote implicitly
  constexpr Jet2(double value, double first, double second) : v(value), d(first), dd(second) {}

  /// The independent variable itself at x: (x, 1, 0).
  static constexpr Jet2 variable(double x) { return Jet2(x, 1.0, 0.0); }

  Jet2& operator+=(const Jet2& o) { v += o.v; d += o.d; dd += o.dd; return *this; }
  Jet2& operator-=(const Jet2& o) { v -= o.v; d -= o.d; dd -= o.dd; return *this; }
  Jet2& operator*=(const Jet2& o) { *this = Jet2(v * o.v, d * o.v + v * o.d, dd * o.v + 2.0 * d * o.d + v * o.dd); return *this; }
};

/// Apply a scalar function given its value and first two derivatives at x.v (the chain rule).
inline Jet2 chain(const Jet2& x, double f, double f1, double f2) {
  return Jet2(f, f1 * x.d, f2 * x.d * x.d + f1 * x.dd);
}

inline Jet2 operator+(Jet2 a, const Jet2& b) { return a += b; }
inline Jet2 operator-(Jet2 a, const Jet2& b) { return a -= b; }
inline Jet2 operator*(Jet2 a, const Jet2& b) { return a *= b; }
inline Jet2 operator-(const Jet2& a) { return Jet2(-a.v, -a.d, -a.dd); }
inline Jet2 operator+(const Jet2& a) { return a; }
inline Jet2 operator+(Jet2 a, double b) { a.v += b; return a; }
inline Jet2 operator+(double a, Jet2 b) { b.v += a; return b; }
inline Jet2 operator-(Jet2 a, double b) { a.v -= b; return a; }
inline Jet2 operator-(double a, const Jet2& b) { return Jet2(a - b.v, -b.d, -b.dd); }
inline Jet2 operator*(const Jet2& a, double b) { return Jet2(a.v * b, a.d * b, a.dd * b); }
inline Jet2 operator*(double a, const Jet2& b) { return Jet2(a * b.v, a * b.d, a * b.dd); }
inline Jet2 operator/(const Jet2& a, double b) { return a * (1.0 / b); }

inline Jet2 reciprocal(const Jet2& b) {
  const double inv = 1.0 / b.v;
  return chain(b, inv, -inv * inv, 2.0 * inv * inv * inv);
}
inline Jet2 operator/(const Jet2& a, const Jet2& b) { return a * reciprocal(b); }
inline Jet2 operator/(double a, const Jet2& b) { return a * reciprocal(b); }

inline Jet2 sin(const Jet2& x) {
  const double s = std::sin(x.v), c = std::cos(x.v);
  return chain(x, s, c, -s);
}
inline Jet2 cos(const Jet2& x) {
  const double s = std::sin(x.v), c = std::cos(x.v);
  return chain(x, c, -s, -c);
}
inline Jet2 exp(const Jet2& x) {
  const double e = std::exp(x.v);
  return chain(x, e, e, e);
}
/// sqrt, defined for x.v > 0 (the derivatives are unbounded at 0).
inline Jet2 sqrt(const Jet2& x) {
  const double r = std::sqrt(x.v);
  return chain(x, r, 0.5 / r, -0.25 / (r * x.v));
}
inline Jet2 atan2(const Jet2& y, const Jet2& x) {
  const double r2 = x.v * x.v + y.v * y.v;
  const double cross1 = x.v * y.d - y.v * x.d;
  const double dot1 = x.v * x.d + y.v * y.d;
  const double cross2 = x.v * y.dd - y.v * x.dd;
  return Jet2(std::atan2(y.v, x.v), cross1 / r2, cross2 / r2 - 2.0 * cross1 * dot1 / (r2 * r2));
}

/// The value part of a scalar, for code templated on double or Jet2 (e.g. to pick a piecewise segment).
inline double value_of(double x) { return x; }
inline double value_of(const Jet2& x) { return x.v; }

}  // namespace tiptrack::sim
