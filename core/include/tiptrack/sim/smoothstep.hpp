#pragma once
// The quintic smoothstep s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ on τ ∈ [0, 1] (clamped outside): s(0) = 0, s(1) = 1 and
// s', s'' vanish at both ends, so a transition shaped by it is C² where it joins constant segments.
// Its integral S(τ) = ∫₀^τ s = 2.5τ⁴ − 3τ⁵ + τ⁶ (S(1) = ½) shapes the angle of a C² rate step.
#include "tiptrack/sim/jet2.hpp"

namespace tiptrack::sim {

template <class S>
S smoothstep5(const S& tau) {
  if (value_of(tau) <= 0.0) return S(0.0);
  if (value_of(tau) >= 1.0) return S(1.0);
  const S t2 = tau * tau;
  return t2 * tau * (10.0 + tau * (-15.0 + 6.0 * tau));
}

template <class S>
S smoothstep5_integral(const S& tau) {
  if (value_of(tau) <= 0.0) return S(0.0);
  if (value_of(tau) >= 1.0) return 0.5 + (tau - 1.0);  // s = 1 beyond the end
  const S t2 = tau * tau;
  return t2 * t2 * (2.5 + tau * (-3.0 + tau));
}

}  // namespace tiptrack::sim
