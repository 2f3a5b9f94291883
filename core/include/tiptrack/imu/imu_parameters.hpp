#pragma once
// ImuParameters: one unit's concrete deterministic error values, drawn from an ImuSpec and a seed
// (draw_imu_parameters), or ideal(). SI units; [u] = rad/s for the gyro triad, m/s² for the accelerometer.
#include "tiptrack/common/types.hpp"
#include "tiptrack/imu/imu_spec.hpp"

#include <cstdint>

namespace tiptrack::imu {

using ThermalCoefficients = Eigen::Matrix<double, 3, kThermalOrder>;  ///< column k-1: coefficient of ΔT^k

struct TriadParameters {
  Vec3 turn_on_bias = Vec3::Zero();   ///< [u], at T_ref
  Vec3 scale_factor = Vec3::Zero();   ///< linear scale-factor error k (gain 1 + k), diagonal of M/N - I
  Vec3 asymmetry = Vec3::Zero();      ///< gain 1 + k + a for positive, 1 + k - a for negative inputs
  Vec3 nonlinearity = Vec3::Zero();   ///< quadratic coefficient n: output += n·u², 1/[u]
  Mat3 non_orthogonality = Mat3::Zero();  ///< the six off-diagonal terms of M/N (diagonal zero), rad
  Vec3 mounting = Vec3::Zero();       ///< triad-to-body rotation vector (small angles), rad
  ThermalCoefficients bias_temperature = ThermalCoefficients::Zero();          ///< [u]/°C^k
  ThermalCoefficients scale_factor_temperature = ThermalCoefficients::Zero();  ///< 1/°C^k
  Vec3 bias_hysteresis = Vec3::Zero();  ///< [u] per °C/s of sensor temperature rate

  /// The linear map from body-frame input to triad axes: (I + non_orthogonality) · C_triad_body.
  Mat3 axis_map() const;
};

struct ImuParameters {
  TriadParameters gyro;
  TriadParameters accel;
  Mat3 g_sensitivity = Mat3::Zero();  ///< gyro rate error per body specific force, (rad/s)/(m/s²)

  /// A perfect unit: every deterministic error zero.
  static ImuParameters ideal() { return ImuParameters{}; }
};

/// Draw one unit from the spec's unit-to-unit spreads. Same (spec, seed) → same unit; different seeds →
/// different units. Gaussian (zero mean, the spec's 1σ) for every term except the nonlinearity, which is
/// uniform within ±its bound.
ImuParameters draw_imu_parameters(const ImuSpec& spec, std::uint64_t seed);

}  // namespace tiptrack::imu
