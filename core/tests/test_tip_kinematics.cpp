// Tool-tip kinematics (thesis eq. 2.20–2.30, full rotation) and the tip navigator's interval-integral form.
#include "tiptrack/common/rotation.hpp"
#include "tiptrack/nav/tip_kinematics.hpp"
#include "tiptrack/nav/tip_navigator.hpp"
#include "tiptrack/sim/imu_synthesizer.hpp"
#include "tiptrack/sim/rigid_body.hpp"

#include <gtest/gtest.h>

#include <memory>

namespace tiptrack::nav {
namespace {

const Vec3 kGravity(0.0, 0.0, kStandardGravity);

KinematicState arbitrary_imu_state() {
  KinematicState s;
  s.position = Vec3(0.1, -0.2, 0.3);
  s.velocity = Vec3(0.5, 0.1, -0.3);
  s.acceleration = Vec3(-1.0, 2.0, 0.5);
  s.q_nb = quat_from_euler(0.7, -0.4, 2.5);  // far from level: no small-angle shortcut would survive
  s.omega_b = Vec3(1.5, -2.0, 0.7);
  s.omega_dot_b = Vec3(-8.0, 3.0, 12.0);
  return s;
}

TEST(TipKinematics, MatchesTheRigidBodyTransferAtArbitraryAttitude) {
  const KinematicState imu = arbitrary_imu_state();
  const Vec3 r(0.01, -0.02, 0.15);
  const KinematicState tip = sim::tip_point_state(imu, r);
  const Vec3 f_b = imu.q_nb.conjugate() * (imu.acceleration - kGravity);  // f = a − g, in body
  EXPECT_LT((tip_position(imu.position, imu.q_nb, r) - tip.position).norm(), 1e-15);
  EXPECT_LT((tip_velocity(imu.velocity, imu.q_nb, imu.omega_b, r) - tip.velocity).norm(), 1e-14);
  EXPECT_LT((tip_acceleration(imu.q_nb, f_b, imu.omega_b, imu.omega_dot_b, r) - tip.acceleration).norm(), 1e-13);
  // The thesis' split (eq. 2.24, 2.25, 2.30) gives the same acceleration.
  const TipAccelerationTerms terms = tip_acceleration_terms(imu.q_nb, f_b, imu.omega_b, imu.omega_dot_b, r, kGravity);
  EXPECT_LT((terms.tip_acceleration_n - tip.acceleration).norm(), 1e-13);
  EXPECT_LT((terms.tangential_b - imu.omega_dot_b.cross(-r)).norm(), 1e-15);
  // Inverses.
  EXPECT_LT((imu_position_from_tip(tip.position, imu.q_nb, r) - imu.position).norm(), 1e-15);
  EXPECT_LT((imu_velocity_from_tip(tip.velocity, imu.q_nb, imu.omega_b, r) - imu.velocity).norm(), 1e-14);
}

TEST(TipKinematics, PivotingTipHasZeroAccelerationThroughEquation223) {
  // Thesis §2.3: rotating about a fixed tip, the accelerometers read only the coning/sculling terms and
  // a_P from eq. 2.23 (full form) is zero. Exact IMU-point kinematics from the pivot trajectory.
  const auto trajectory =
      std::shared_ptr<const sim::Trajectory>(sim::make_trajectory("pivot-cone", sim::TrajectoryOptions{}));
  sim::SynthesisConfig config;
  const sim::ImuSynthesizer synthesizer(trajectory, config);
  for (const double t : {0.3, 1.1, 2.7, 4.2}) {
    const KinematicState imu = synthesizer.imu_truth(t);
    const Vec3 f_b = synthesizer.specific_force_b(imu);
    const Vec3 a_tip = tip_acceleration(imu.q_nb, f_b, imu.omega_b, imu.omega_dot_b, config.tip_offset_b);
    EXPECT_LT(a_tip.norm(), 1e-10) << t;
    EXPECT_GT(imu.acceleration.norm(), 0.1) << t;  // the IMU point does accelerate: the terms cancel
  }
}

TEST(RateFromIncrements, ExactForLinearRatesWithUnequalIntervals) {
  // ω(t) = a + b t; intervals (0, 0.013] and (0.013, 0.021].
  const Vec3 a(0.3, -1.0, 2.0), b(5.0, 7.0, -3.0);
  auto integral = [&](double t0, double t1) { return Vec3(a * (t1 - t0) + 0.5 * b * (t1 * t1 - t0 * t0)); };
  const double t0 = 0.0, t1 = 0.013, t2 = 0.021;
  const Vec3 at_end = rate_at_end(integral(t1, t2), t2 - t1, integral(t0, t1), t1 - t0);
  EXPECT_LT((at_end - (a + b * t2)).norm(), 1e-12);
  EXPECT_LT((rate_derivative(integral(t1, t2), t2 - t1, integral(t0, t1), t1 - t0) - b).norm(), 1e-10);
}

TEST(TipNavigator, TipStaysConsistentWithTheImuPointAndLeverArm) {
  // The interval integrals telescope: p_tip = p_A + C r at every step, to rounding.
  const auto trajectory =
      std::shared_ptr<const sim::Trajectory>(sim::make_trajectory("hand-3d", sim::TrajectoryOptions{}));
  sim::SynthesisConfig config;
  const sim::ImuSynthesizer synthesizer(trajectory, config);
  const KinematicState tip0 = synthesizer.tip_truth(0.0);
  const KinematicState imu0 = synthesizer.imu_truth(0.0);
  TipNavigator navigator = TipNavigator::from_tip(0, tip0.position, tip0.velocity, tip0.q_nb, config.tip_offset_b,
                                                  imu0.omega_b);
  EXPECT_LT((navigator.imu_state().position - imu0.position).norm(), 1e-15);
  EXPECT_LT((navigator.imu_state().velocity - imu0.velocity).norm(), 1e-14);
  EXPECT_LT((navigator.tip().velocity - tip0.velocity).norm(), 1e-14);
  double worst = 0.0;
  for (int k = 1; k <= 500; ++k) {
    const TipState& tip = navigator.update(synthesizer.increment(k));
    const NavState& imu = navigator.imu_state();
    worst = std::max(worst, (tip.position - tip_position(imu.position, imu.q_nb, config.tip_offset_b)).norm());
  }
  EXPECT_LT(worst, 1e-13);
  // The tip velocity uses ω(t_k) from two increments (O(h²)): with tremor to 17 Hz it is good to a few
  // mm/s (measured 4.2e-3 m/s at 100 Hz); it is not an input of the position.
  const KinematicState truth = synthesizer.tip_truth(synthesizer.sample_time(500));
  EXPECT_LT((navigator.tip().velocity - truth.velocity).norm(), 2e-2);
}

}  // namespace
}  // namespace tiptrack::nav
