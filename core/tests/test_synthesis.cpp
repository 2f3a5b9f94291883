// IMU synthesis: closed forms (static, constant rate, coning), quadrature convergence, lever arm, earth rate
// and jitter.
#include <gtest/gtest.h>

#include "tiptrack/common/rotation.hpp"
#include "tiptrack/sim/coning.hpp"
#include "tiptrack/sim/imu_synthesizer.hpp"

#include <cmath>

using namespace tiptrack;
using namespace tiptrack::sim;

namespace {

std::shared_ptr<const Trajectory> trajectory(const std::string& name, const TrajectoryOptions& o = {}) {
  return make_trajectory(name, o);
}

}  // namespace

TEST(Synthesis, StaticLevelToolReadsMinusGravity) {
  const ImuSynthesizer synth(trajectory("static"), SynthesisConfig{});
  for (const std::int64_t k : {1, 2, 100, 1080000}) {
    const ImuIncrement inc = synth.increment(k);
    EXPECT_EQ(inc.t_ns, k * 10000000);
    EXPECT_DOUBLE_EQ(inc.dt, 0.01);
    EXPECT_EQ(inc.delta_theta, Vec3::Zero());
    EXPECT_NEAR(inc.delta_velocity.x(), 0.0, 1e-18);
    EXPECT_NEAR(inc.delta_velocity.y(), 0.0, 1e-18);
    // The quadrature weights sum to 2 to rounding: relative error a few eps.
    EXPECT_NEAR(inc.delta_velocity.z(), -kStandardGravity * 0.01, 1e-14 * kStandardGravity * 0.01);
  }
}

TEST(Synthesis, ConstantRateRotationHasTheClosedForm) {
  // Rotation about body x at 90°/s, IMU at the turntable centre: ω_b = [w, 0, 0] and
  // f^b = −C_n^b g = −g [0, sin wt, cos wt], so over (t0, t1]
  //   Δθ = [w (t1 − t0), 0, 0],  Δv = −g [0, (cos wt0 − cos wt1)/w, (sin wt1 − sin wt0)/w].
  TrajectoryOptions o;
  o.turntable_axis_b = Vec3::UnitX();
  o.turntable_rate_rad_s = 0.5 * M_PI;
  const ImuSynthesizer synth(trajectory("turntable-rate", o), SynthesisConfig{});
  const double w = o.turntable_rate_rad_s, g = kStandardGravity;
  for (const std::int64_t k : {1, 37, 12345}) {
    const double t0 = (k - 1) / 100.0, t1 = k / 100.0;
    const ImuIncrement inc = synth.increment(k);
    const Vec3 dtheta(w * (t1 - t0), 0.0, 0.0);
    const Vec3 dvel = -g * Vec3(0.0, (std::cos(w * t0) - std::cos(w * t1)) / w, (std::sin(w * t1) - std::sin(w * t0)) / w);
    EXPECT_LT((inc.delta_theta - dtheta).norm(), 1e-12 * dtheta.norm()) << k;
    EXPECT_LT((inc.delta_velocity - dvel).norm(), 1e-12 * dvel.norm()) << k;
  }
}

TEST(Synthesis, ConingIncrementsHaveTheClosedForm) {
  const TrajectoryOptions o;  // half-angle 1°, 10 Hz
  const ImuSynthesizer synth(trajectory("coning", o), SynthesisConfig{});
  const double w = 2.0 * M_PI * o.coning_frequency_hz;
  for (std::int64_t k = 1; k <= 200; ++k) {
    const Vec3 expected = coning_delta_theta(o.coning_half_angle_rad, w, (k - 1) / 100.0, k / 100.0);
    const Vec3 got = synth.increment(k).delta_theta;
    EXPECT_LT((got - expected).norm(), 1e-12 * expected.norm()) << k;
    EXPECT_NEAR(got.norm(), expected.norm(), 1e-12 * expected.norm());
  }
}

TEST(Synthesis, QuadratureHasConvergedBelow1e12) {
  // 2 × 5-point Gauss–Legendre against 16 × 5 points, on the motions with the richest spectrum.
  for (const std::string name : {"hand-3d", "planar-path", "pivot-cone", "turntable-steps", "coning"}) {
    SynthesisConfig coarse_config, fine_config;
    fine_config.quadrature_subintervals = 16;
    const auto motion = trajectory(name);
    const ImuSynthesizer coarse(motion, coarse_config), fine(motion, fine_config);
    double worst = 0.0;
    for (std::int64_t k = 1; k < 3000; k += 7) {
      const ImuIncrement a = coarse.increment(k), b = fine.increment(k);
      const double theta_scale = std::max(b.delta_theta.norm(), 1e-6 * b.dt);  // 1e-6 rad/s floor
      worst = std::max(worst, (a.delta_theta - b.delta_theta).norm() / theta_scale);
      worst = std::max(worst, (a.delta_velocity - b.delta_velocity).norm() / b.delta_velocity.norm());
    }
    EXPECT_LT(worst, 1e-12) << name;
  }
}

TEST(Synthesis, LeverArmMovesTheSensedAcceleration) {
  // pivot-roll about a fixed tip: the IMU 0.15 m above it sees the tangential and centripetal terms.
  const auto pivot = trajectory("pivot-roll");
  SynthesisConfig config;
  const ImuSynthesizer synth(pivot, config);
  const double t = 0.73;
  const KinematicState tip = synth.tip_truth(t), imu = synth.imu_truth(t);
  const Vec3 r = config.tip_offset_b;
  EXPECT_LT((imu.position - (tip.position - tip.q_nb * r)).norm(), 1e-15);
  const Vec3 expected = tip.q_nb * (-(tip.omega_dot_b.cross(r) + tip.omega_b.cross(tip.omega_b.cross(r))));
  EXPECT_LT((imu.acceleration - expected).norm(), 1e-13);
  EXPECT_GT(imu.acceleration.norm(), 0.01);
}

TEST(Synthesis, EarthRateAddsToTheGyro) {
  SynthesisConfig config;
  config.earth_rate = true;
  config.latitude_rad = 45.0 * M_PI / 180.0;
  const ImuSynthesizer synth(trajectory("static"), config);
  const ImuIncrement inc = synth.increment(5);
  const Vec3 expected = kEarthRate * 0.01 * Vec3(std::cos(config.latitude_rad), 0.0, -std::sin(config.latitude_rad));
  EXPECT_LT((inc.delta_theta - expected).norm(), 1e-15 * expected.norm() + 1e-22);
  // The IMU sits 0.15 m above the nav origin (p_A = [0, 0, −0.15]): the centripetal term ω_ie × (ω_ie × p_A),
  // ~1e-9 m/s², is the only addition for a tool at rest.
  const Vec3 omega_ie = expected / 0.01;
  const Vec3 p_imu(0.0, 0.0, -0.15);
  const Vec3 expected_dv = 0.01 * (omega_ie.cross(omega_ie.cross(p_imu)) - Vec3(0.0, 0.0, kStandardGravity));
  EXPECT_LT((inc.delta_velocity - expected_dv).norm(), 1e-15 * expected_dv.norm());
}

TEST(Synthesis, JitterIsSeededPerSampleAndKeepsNominalStamps) {
  SynthesisConfig config;
  config.jitter_sigma_s = 1e-4;
  config.seed = 3;
  const auto motion = trajectory("turntable-rate");
  const ImuSynthesizer a(motion, config), b(motion, config);
  config.seed = 4;
  const ImuSynthesizer c(motion, config);
  EXPECT_EQ(a.sampling_instant(17), b.sampling_instant(17));
  EXPECT_NE(a.sampling_instant(17), c.sampling_instant(17));
  const ImuIncrement inc = a.increment(17);
  EXPECT_EQ(inc.t_ns, 170000000);
  EXPECT_DOUBLE_EQ(inc.dt, 0.01);
  // The true interval is τ_17 − τ_16: a constant rate integrates over it exactly.
  const double true_interval = a.sampling_instant(17) - a.sampling_instant(16);
  EXPECT_NEAR(inc.delta_theta.z(), motion->tip_state(0).omega_b.z() * true_interval, 1e-15);
  // The offsets have the configured spread: N = 20000 gives a standard error of 0.5 % on σ.
  double sum = 0.0, sum_sq = 0.0;
  const int n = 20000;
  for (int k = 0; k < n; ++k) {
    const double e = a.sampling_instant(k) - a.sample_time(k);
    sum += e;
    sum_sq += e * e;
  }
  const double mean = sum / n, sigma = std::sqrt(sum_sq / n - mean * mean);
  EXPECT_NEAR(sigma, 1e-4, 0.03e-4);
  EXPECT_NEAR(mean, 0.0, 5.0 * 1e-4 / std::sqrt(n));
}

TEST(Synthesis, BadConfigurationIsRejected) {
  SynthesisConfig config;
  config.rate_hz = 0.0;
  EXPECT_THROW(ImuSynthesizer(trajectory("static"), config), std::invalid_argument);
  EXPECT_THROW(ImuSynthesizer(nullptr, SynthesisConfig{}), std::invalid_argument);
}

TEST(Synthesis, TimeStampsAreOnTheNanosecondClock) {
  SynthesisConfig config;
  config.rate_hz = 3.0;
  const ImuSynthesizer synth(trajectory("static"), config);
  EXPECT_EQ(synth.sample_time_ns(1), 333333333);
  EXPECT_EQ(synth.sample_time_ns(3), 1000000000);
  EXPECT_EQ(synth.sample_time_ns(32400000), 10800000000000000);
}
