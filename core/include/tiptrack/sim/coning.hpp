#pragma once
// Classical coning (Savage, "Strapdown inertial navigation integration algorithm design", part 1):
//   q(t) = [cos(α/2), sin(α/2) cos Ωt, sin(α/2) sin Ωt, 0],
// a rotation by the half-angle α about a horizontal axis that itself turns at Ω; the body z axis sweeps a
// cone of half-angle α. With ω_b = 2 vec(q* ⊗ q̇):
//   ω_b = [−Ω sin α sin Ωt,  Ω sin α cos Ωt,  −Ω (1 − cos α)],
// so over (t0, t1] the exact increments are
//   Δθ_x = sin α (cos Ωt1 − cos Ωt0),  Δθ_y = sin α (sin Ωt1 − sin Ωt0),  Δθ_z = −Ω (1 − cos α)(t1 − t0),
// while the attitude after a whole period returns to the start: integrating Δθ naively drifts (the coning
// error the mechanization's two-sample correction removes, thesis eq. 2.46–2.48).
#include "tiptrack/sim/jet_pose.hpp"

namespace tiptrack::sim {

template <class S>
JetQuat<S> coning_quaternion(double half_angle_rad, const S& cone_phase) {
  using std::cos;
  using std::sin;
  const double s = std::sin(0.5 * half_angle_rad);
  return {S(std::cos(0.5 * half_angle_rad)), s * cos(cone_phase), s * sin(cone_phase), S(0.0)};
}

/// Closed-form Δθ of the classical coning quaternion over (t0, t1] (formula above).
inline Vec3 coning_delta_theta(double half_angle_rad, double angular_frequency, double t0, double t1) {
  const double sa = std::sin(half_angle_rad);
  const double w = angular_frequency;
  return Vec3(sa * (std::cos(w * t1) - std::cos(w * t0)), sa * (std::sin(w * t1) - std::sin(w * t0)),
              -w * (1.0 - std::cos(half_angle_rad)) * (t1 - t0));
}

}  // namespace tiptrack::sim
