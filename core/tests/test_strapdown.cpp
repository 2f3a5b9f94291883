// Strapdown mechanization on motions with closed-form increments: static, constant rotation about a fixed
// axis (in gravity), constant acceleration, Earth rate, and the switches.
#include "tiptrack/common/rotation.hpp"
#include "tiptrack/nav/strapdown.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace tiptrack::nav {
namespace {

const Vec3 kGravity(0.0, 0.0, kStandardGravity);

ImuIncrement make_increment(std::int64_t k, double h, const Vec3& dtheta, const Vec3& dvel) {
  ImuIncrement inc;
  inc.t_ns = seconds_to_ns(k * h);
  inc.dt = h;
  inc.delta_theta = dtheta;
  inc.delta_velocity = dvel;
  return inc;
}

/// Exact increments of a body at rest at a point, spinning at rate w about the body axis u, attitude
/// q(t) = q0 ⊗ exp(u w t). The accelerometers read f_b(t) = R(−wt) x with x = C0ᵀ(−g_n), and by Rodrigues
/// ∫_a^b R(−wt) x dt = x∥ (b−a) + x⊥ (sin wb − sin wa)/w + (u × x)(cos wb − cos wa)/w.
struct ConstantSpin {
  Quat q0;
  Vec3 axis;
  double rate;
  ImuIncrement increment(std::int64_t k, double h) const {
    const double a = (k - 1) * h, b = k * h;
    const Vec3 x = q0.conjugate() * (-kGravity);
    const Vec3 x_par = axis * axis.dot(x);
    const Vec3 x_perp = x - x_par;
    const Vec3 dv = x_par * h + x_perp * (std::sin(rate * b) - std::sin(rate * a)) / rate +
                    axis.cross(x) * (std::cos(rate * b) - std::cos(rate * a)) / rate;
    return make_increment(k, h, axis * rate * h, dv);
  }
  Quat attitude(double t) const { return q0 * quat_from_rotvec(axis * rate * t); }
};

TEST(Strapdown, StaysPutWhenStaticAtAnyAttitude) {
  const Quat q = quat_from_euler(0.3, -0.5, 2.0);
  NavState initial;
  initial.q_nb = q;
  initial.position = Vec3(1.0, 2.0, 3.0);
  const double h = 0.01;
  const Vec3 f_b = q.conjugate() * (-kGravity);
  for (const auto method : {PositionIntegration::kTrapezoid, PositionIntegration::kIncrementSplit}) {
    StrapdownOptions options;
    options.position_integration = method;
    Strapdown nav(initial, options);
    for (int k = 1; k <= 6000; ++k) nav.update(make_increment(k, h, Vec3::Zero(), f_b * h));
    // Only rounding: 6000 steps of ~1e-16 relative on ~10 m/s² · h.
    EXPECT_LT((nav.state().position - initial.position).norm(), 1e-9);
    EXPECT_LT(nav.state().velocity.norm(), 1e-11);
    EXPECT_LT(rotation_angle_between(nav.state().q_nb, q), 1e-12);
    EXPECT_EQ(nav.state().t_ns, seconds_to_ns(60.0));
  }
}

TEST(Strapdown, ConstantAccelerationIsIntegratedExactly) {
  // Constant attitude, constant nav acceleration a: f_b = Cᵀ(a − g); p = ½ a t², v = a t for both
  // position methods (both are exact for constant acceleration).
  const Quat q = quat_from_euler(-0.2, 0.4, -1.0);
  const Vec3 accel(0.3, -0.7, 0.2);
  const Vec3 f_b = q.conjugate() * (accel - kGravity);
  const double h = 0.005, t_end = 10.0;
  for (const auto method : {PositionIntegration::kTrapezoid, PositionIntegration::kIncrementSplit}) {
    StrapdownOptions options;
    options.position_integration = method;
    NavState initial;
    initial.q_nb = q;
    Strapdown nav(initial, options);
    const int steps = static_cast<int>(std::lround(t_end / h));
    for (int k = 1; k <= steps; ++k) nav.update(make_increment(k, h, Vec3::Zero(), f_b * h));
    EXPECT_LT((nav.state().velocity - accel * t_end).norm(), 1e-10);
    EXPECT_LT((nav.state().position - 0.5 * accel * t_end * t_end).norm(), 1e-9);
  }
}

TEST(Strapdown, ConstantSpinInGravityKeepsAttitudeExactAndPositionToSecondOrder) {
  // Spin at 1 rad/s about a tilted body axis while sitting still in gravity. Δθ is parallel from step to
  // step, so the coning term vanishes and the attitude is exact to rounding. The velocity/position errors
  // are the mechanization's truncation. The rotation terms ½Θ + Θ²/6 + (½Σi²s_i)Θ³ make the velocity
  // increment match the exact Bernoulli series to Θ³ (strapdown.cpp); without the Θ² term the position
  // was off by 0.29 m after 60 s, with Θ² but not Θ³ by 0.72 mm. Measured now (60 s): 7.3e-7 m at
  // h = 10 ms, 4.6e-8 m at 5 ms (ratio 16: fourth order), trapezoid 7.2e-7 m.
  const ConstantSpin spin{quat_from_euler(0.1, 0.2, 0.3), Vec3(1.0, 2.0, 0.5).normalized(), 1.0};
  auto run = [&](double h, PositionIntegration method, NavState& out) {
    StrapdownOptions options;
    options.position_integration = method;
    NavState initial;
    initial.q_nb = spin.q0;
    Strapdown nav(initial, options);
    nav.prime(spin.increment(0, h));
    const int steps = static_cast<int>(std::lround(60.0 / h));
    for (int k = 1; k <= steps; ++k) nav.update(spin.increment(k, h));
    out = nav.state();
  };
  NavState coarse, fine, trapezoid;
  run(0.01, PositionIntegration::kIncrementSplit, coarse);
  run(0.005, PositionIntegration::kIncrementSplit, fine);
  run(0.01, PositionIntegration::kTrapezoid, trapezoid);
  EXPECT_LT(rotation_angle_between(coarse.q_nb, spin.attitude(60.0)), 1e-11);
  EXPECT_LT(coarse.position.norm(), 2e-6);
  EXPECT_GT(coarse.position.norm() / fine.position.norm(), 10.0);  // fourth order: 16
  EXPECT_LT(trapezoid.position.norm(), 2e-6);
}

TEST(Strapdown, ConingSwitchIsInertForAFixedAxis) {
  const ConstantSpin spin{Quat::Identity(), Vec3::UnitX(), 2.0};
  StrapdownOptions off;
  off.coning_compensation = false;
  Strapdown with(NavState{}, StrapdownOptions{}), without(NavState{}, off);
  for (int k = 1; k <= 100; ++k) {
    with.update(spin.increment(k, 0.01));
    without.update(spin.increment(k, 0.01));
  }
  EXPECT_LT(rotation_angle_between(with.state().q_nb, without.state().q_nb), 1e-14);
}

TEST(Strapdown, EarthRateOptionRemovesTheSensedEarthRotation) {
  // A tool at rest at latitude 45°: the gyros sense Cᵀ ω_ie. With the option the attitude stays, without
  // it the attitude turns at Ω (7.29e-5 rad/s → 4.4e-3 rad in 60 s).
  const double latitude = M_PI / 4;
  const Vec3 earth_n = kEarthRate * Vec3(std::cos(latitude), 0.0, -std::sin(latitude));
  const Quat q = quat_from_euler(0.1, -0.1, 0.7);
  const Vec3 f_b = q.conjugate() * (-kGravity);
  const Vec3 omega_b = q.conjugate() * earth_n;
  StrapdownOptions on;
  on.earth_rate = true;
  on.latitude_rad = latitude;
  NavState initial;
  initial.q_nb = q;
  Strapdown with(initial, on), without(initial, StrapdownOptions{});
  EXPECT_LT((with.earth_rate_n() - earth_n).norm(), 1e-18);
  const double h = 0.01;
  for (int k = 1; k <= 6000; ++k) {
    // Over 60 s the body (fixed to the Earth) keeps its attitude in the Earth-fixed NED frame.
    const ImuIncrement inc = make_increment(k, h, omega_b * h, f_b * h);
    with.update(inc);
    without.update(inc);
  }
  EXPECT_LT(rotation_angle_between(with.state().q_nb, q), 1e-12);
  EXPECT_NEAR(rotation_angle_between(without.state().q_nb, q), kEarthRate * 60.0, 1e-9);
  EXPECT_LT(with.state().position.norm(), 1e-9);
}

TEST(Strapdown, RejectsNonPositiveInterval) {
  Strapdown nav;
  EXPECT_THROW(nav.update(make_increment(1, 0.0, Vec3::Zero(), Vec3::Zero())), std::invalid_argument);
}

TEST(Strapdown, PrefilterOptionDropsGravityAndHoldsStillAtRest) {
  // With the thesis band-pass on, a static tilted tool (constant input) reads zero after the filter and g_n
  // is not added: the navigator stays put (start-up transient of the high-pass included: the filter starts
  // from zero state, so the step in f excites it; the position moves by the step response's integral).
  const Quat q = quat_from_euler(0.2, 0.1, 0.0);
  const Vec3 f_b = q.conjugate() * (-kGravity);
  StrapdownOptions options;
  options.prefilter.enabled = true;
  NavState initial;
  initial.q_nb = q;
  Strapdown nav(initial, options);
  const double h = 0.01;
  for (int k = 1; k <= 3000; ++k) nav.update(make_increment(k, h, Vec3::Zero(), f_b * h));
  // The band-pass has zero DC gain: after the transient the velocity returns to a constant, the
  // acceleration decays to zero. Check the velocity has stopped changing.
  const Vec3 v1 = nav.state().velocity;
  for (int k = 3001; k <= 3100; ++k) nav.update(make_increment(k, h, Vec3::Zero(), f_b * h));
  EXPECT_LT((nav.state().velocity - v1).norm(), 1e-6);
  EXPECT_LT(rotation_angle_between(nav.state().q_nb, q), 1e-12);
}

}  // namespace
}  // namespace tiptrack::nav
