#include <gtest/gtest.h>

#include <cmath>

#include "tiptrack/common/biquad.hpp"

using namespace tiptrack;

namespace {
// Steady-state gain of a biquad at frequency f: run a sine through it and demodulate the second half of the
// output against sin and cos (a lock-in measurement, exact over whole periods, which f·40 s is for the frequencies tested; no dependence on sample phase).
double measured_gain(const BiquadCoefficients& c, double f, double fs) {
  Biquad<1> filter(c);
  const int n = 2 * static_cast<int>(std::lround(40.0 * fs));  // the demodulated half is 40 s: whole periods here
  double in_phase = 0.0, quadrature = 0.0;
  for (int k = 0; k < n; ++k) {
    const double phase = 2 * M_PI * f * k / fs;
    const double y = filter.step(Eigen::Matrix<double, 1, 1>(std::sin(phase)))(0);
    if (k >= n / 2) {
      in_phase += y * std::sin(phase);
      quadrature += y * std::cos(phase);
    }
  }
  return 2.0 * std::hypot(in_phase, quadrature) / (n / 2);
}
}  // namespace

TEST(Biquad, ButterworthLowpassIsMinus3dBAtCutoff) {
  const auto c = BiquadCoefficients::butterworth_lowpass(30.0, 100.0);
  EXPECT_NEAR(measured_gain(c, 30.0, 100.0), 1.0 / std::sqrt(2.0), 2e-3);
  EXPECT_NEAR(measured_gain(c, 0.5, 100.0), 1.0, 1e-3);
}

TEST(Biquad, ButterworthHighpassBlocksDcAndPassesHighFrequencies) {
  const auto c = BiquadCoefficients::butterworth_highpass(0.5, 100.0);
  EXPECT_NEAR(measured_gain(c, 0.5, 100.0), 1.0 / std::sqrt(2.0), 2e-3);
  EXPECT_NEAR(measured_gain(c, 10.0, 100.0), 1.0, 1e-3);
  Biquad<1> filter(c);
  double y = 1.0;
  for (int k = 0; k < 5000; ++k) y = filter.step(Eigen::Matrix<double, 1, 1>(1.0))(0);
  EXPECT_NEAR(y, 0.0, 1e-9);
}

TEST(Biquad, ResetToSteadyInputHasNoTransient) {
  Biquad<3> filter(BiquadCoefficients::butterworth_lowpass(2.0, 100.0));
  const Eigen::Vector3d level(1.0, -2.0, 9.8);
  filter.reset(level);
  EXPECT_LT((filter.step(level) - level).norm(), 1e-12);
}

TEST(Biquad, RejectsCutoffAboveNyquist) {
  EXPECT_THROW(BiquadCoefficients::butterworth_lowpass(60.0, 100.0), std::invalid_argument);
}
