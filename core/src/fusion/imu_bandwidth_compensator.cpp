#include "tiptrack/fusion/imu_bandwidth_compensator.hpp"

#include <Eigen/Dense>

#include <cmath>

namespace tiptrack::fusion {

namespace {

constexpr int M = kCompensatorTaps;
using Series = Eigen::Matrix<double, M, 1>;

/// Coefficients of x^k (k < M) of P(e^{−x}) = Σ_i p_i e^{−i x}.
Series series_of(const double* p, int count) {
  Series s = Series::Zero();
  double factorial = 1.0;
  for (int k = 0; k < M; ++k) {
    if (k > 0) factorial *= k;
    for (int i = 0; i < count; ++i) s[k] += p[i] * std::pow(-static_cast<double>(i), k) / factorial;
  }
  return s;
}

CompensatorTaps taps_for(double bandwidth_hz, double sample_rate_hz) {
  const double cutoff = imu::effective_bandwidth_hz(bandwidth_hz, sample_rate_hz);
  if (!(cutoff > 0.0)) return identity_taps();
  return inverse_taps(BiquadCoefficients::butterworth_lowpass(cutoff, sample_rate_hz));
}

}  // namespace

CompensatorTaps identity_taps() {
  CompensatorTaps taps{};
  taps[0] = 1.0;
  return taps;
}

CompensatorTaps inverse_taps(const BiquadCoefficients& c) {
  const double numerator[3] = {c.b0, c.b1, c.b2};
  const double denominator[3] = {1.0, c.a1, c.a2};
  const Series n = series_of(numerator, 3), d = series_of(denominator, 3);
  Series gamma;  // D/N by series division
  for (int k = 0; k < M; ++k) {
    double sum = d[k];
    for (int j = 0; j < k; ++j) sum -= gamma[j] * n[k - j];
    gamma[k] = sum / n[0];
  }
  Eigen::Matrix<double, M, M> system;
  double factorial = 1.0;
  for (int k = 0; k < M; ++k) {
    if (k > 0) factorial *= k;
    for (int i = 0; i < M; ++i) system(k, i) = std::pow(-static_cast<double>(i), k) / factorial;
  }
  const Series taps = system.fullPivLu().solve(gamma);
  CompensatorTaps out{};
  for (int i = 0; i < M; ++i) out[i] = taps[i];
  return out;
}

ImuBandwidthCompensator::ImuBandwidthCompensator(const imu::ImuSpec& spec)
    : ImuBandwidthCompensator(spec.gyro.bandwidth_hz, spec.accel.bandwidth_hz, spec.sample_rate_hz) {}

ImuBandwidthCompensator::ImuBandwidthCompensator(double gyro_bandwidth_hz, double accel_bandwidth_hz,
                                                 double sample_rate_hz)
    : gyro_taps_(taps_for(gyro_bandwidth_hz, sample_rate_hz)),
      accel_taps_(taps_for(accel_bandwidth_hz, sample_rate_hz)) {}

ImuIncrement ImuBandwidthCompensator::compensate(const ImuIncrement& measured) {
  if (count_ == 0) {
    theta_.fill(measured.delta_theta);
    velocity_.fill(measured.delta_velocity);
    head_ = 0;
  } else {
    head_ = (head_ + 1) % M;
    theta_[head_] = measured.delta_theta;
    velocity_[head_] = measured.delta_velocity;
  }
  count_ = 1;
  ImuIncrement out = measured;
  out.delta_theta.setZero();
  out.delta_velocity.setZero();
  for (int i = 0; i < M; ++i) {
    const int index = (head_ - i + M) % M;
    out.delta_theta += gyro_taps_[i] * theta_[index];
    out.delta_velocity += accel_taps_[i] * velocity_[index];
  }
  return out;
}

}  // namespace tiptrack::fusion
