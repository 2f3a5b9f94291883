// The thesis' band-pass pre-filter (thesis §2.2.8): 2nd-order Butterworth HP 0.5 Hz then LP 2 Hz.
#include "tiptrack/nav/prefilter.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace tiptrack::nav {
namespace {

/// Steady-state amplitude of the filter's output for a unit sine at f on one channel, at 100 Hz.
double measured_gain(double frequency_hz) {
  BandPassPrefilter filter(100.0);
  double peak = 0.0;
  const int settle = 3000, measure = 2000;
  for (int k = 0; k < settle + measure; ++k) {
    const double x = std::sin(2.0 * M_PI * frequency_hz * k / 100.0);
    Vec3 rate, force;
    filter.step(Vec3(x, 0.0, 0.0), Vec3(0.0, x, 0.0), rate, force);
    if (k >= settle) peak = std::max(peak, std::abs(rate.x()));
    EXPECT_DOUBLE_EQ(rate.x(), force.y());  // same filter on every channel
  }
  return peak;
}

/// |H| of the analogue prototype: 1/√(1 + (fc/f)⁴) for the HP times 1/√(1 + (f/fc)⁴) for the LP.
double butterworth_gain(double f) {
  return 1.0 / std::sqrt(1.0 + std::pow(0.5 / f, 4)) / std::sqrt(1.0 + std::pow(f / 2.0, 4));
}

TEST(Prefilter, PassesTheBandAndRejectsDcAndTremor) {
  // Bilinear transform with pre-warping: within 1 % of the analogue response at 1 Hz, 100 Hz sampling
  // (the sampled peak of a 1 Hz sine at 100 Hz is within cos(π/100)… of the amplitude: 0.05 %).
  EXPECT_NEAR(measured_gain(1.0), butterworth_gain(1.0), 0.01);
  EXPECT_NEAR(measured_gain(0.5), butterworth_gain(0.5), 0.01);  // −3 dB of the HP × LP at 0.5 Hz
  EXPECT_LT(measured_gain(10.0), 1.2 * butterworth_gain(10.0));  // tremor: ~0.04
  EXPECT_LT(measured_gain(0.05), 1.2 * butterworth_gain(0.05));  // slow motion / drift: ~0.01
}

TEST(Prefilter, RemovesGravityFromAStaticAccelerometer) {
  // What the thesis' choice also does: a constant −g reaction decays to zero.
  BandPassPrefilter filter(100.0);
  ImuIncrement inc;
  inc.dt = 0.01;
  inc.delta_velocity = Vec3(0.0, 0.0, -kStandardGravity) * inc.dt;
  ImuIncrement out;
  for (int k = 0; k < 3000; ++k) out = filter.apply(inc);
  EXPECT_LT(out.delta_velocity.norm() / inc.dt, 1e-6 * kStandardGravity);
}

TEST(Prefilter, RejectsCutOffsAboveNyquist) {
  EXPECT_THROW(BandPassPrefilter(3.0), std::invalid_argument);  // LP 2 Hz above Nyquist 1.5 Hz
}

}  // namespace
}  // namespace tiptrack::nav
