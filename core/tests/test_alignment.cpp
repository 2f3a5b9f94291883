// Initial alignment in the reference holder (thesis §1.3): roll/pitch from gravity, heading from the holder.
#include "tiptrack/common/rotation.hpp"
#include "tiptrack/nav/alignment.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

namespace tiptrack::nav {
namespace {

std::vector<ImuIncrement> static_window(const Quat& q_nb, int count, double h, double noise_sigma,
                                        std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, noise_sigma);
  const Vec3 f_b = q_nb.conjugate() * Vec3(0.0, 0.0, -kStandardGravity);
  std::vector<ImuIncrement> window(static_cast<std::size_t>(count));
  for (int k = 0; k < count; ++k) {
    window[k].t_ns = seconds_to_ns((k + 1) * h);
    window[k].dt = h;
    window[k].delta_velocity = (f_b + Vec3(noise(rng), noise(rng), noise(rng))) * h;
  }
  return window;
}

TEST(Alignment, RecoversRollPitchTakesHeadingFromHolderAndPlacesTheTip) {
  const double roll = 0.35, pitch = -0.6, heading = 2.2;
  const Quat q_true = quat_from_euler(roll, pitch, heading);
  HolderReference holder;
  holder.tip_position_n = Vec3(0.2, -0.1, 0.05);
  holder.heading_rad = heading;
  const AlignmentResult result = align_in_holder(static_window(q_true, 100, 0.01, 0.0, 1), holder);
  EXPECT_NEAR(result.roll_rad, roll, 1e-12);
  EXPECT_NEAR(result.pitch_rad, pitch, 1e-12);
  EXPECT_NEAR(result.yaw_rad, heading, 0.0);
  EXPECT_LT(rotation_angle_between(result.state.q_nb, q_true), 1e-12);
  EXPECT_EQ(result.state.velocity.norm(), 0.0);
  EXPECT_LT((tip_position(result.state.position, result.state.q_nb, default_lever_arm()) - holder.tip_position_n).norm(),
            1e-15);
  EXPECT_EQ(result.state.t_ns, seconds_to_ns(1.0));
}

TEST(Alignment, NoiseAveragesDownAsExpected) {
  // Accelerometer white noise σ per sample over N samples: tilt error ≈ σ / (g √N). With σ = 0.05 m/s²,
  // N = 1000: 1.6e-4 rad (1σ); 5σ bound.
  const Quat q_true = quat_from_euler(-0.2, 0.1, 0.0);
  const AlignmentResult result = align_in_holder(static_window(q_true, 1000, 0.01, 0.05, 7), HolderReference{});
  const double one_sigma = 0.05 / (kStandardGravity * std::sqrt(1000.0));
  EXPECT_LT(rotation_angle_between(result.state.q_nb, q_true), 5.0 * one_sigma);
}

TEST(Alignment, RejectsAMovingOrEmptyWindow) {
  std::vector<ImuIncrement> window = static_window(Quat::Identity(), 10, 0.01, 0.0, 1);
  for (ImuIncrement& inc : window) inc.delta_velocity *= 1.2;  // 20 % more than g: not static
  EXPECT_THROW(align_in_holder(window, HolderReference{}), std::invalid_argument);
  EXPECT_THROW(align_in_holder(std::vector<ImuIncrement>{}, HolderReference{}), std::invalid_argument);
}

}  // namespace
}  // namespace tiptrack::nav
