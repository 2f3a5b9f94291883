#include "tiptrack/fusion/eskf_options.hpp"

#include "tiptrack/imu/gauss_markov.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace tiptrack::fusion {

namespace {

/// √(2σ²/T + K²): the drift density of a bias (short-term growth of its GM part plus its random walk).
double drift_density(const imu::TriadNoiseDensities& triad) {
  const double gm = triad.bias_correlation_time_s > 0.0
                        ? 2.0 * triad.bias_instability_sigma * triad.bias_instability_sigma / triad.bias_correlation_time_s
                        : 0.0;
  return std::sqrt(gm + triad.rate_random_walk * triad.rate_random_walk);
}

}  // namespace

EskfNoise EskfNoise::from_imu(const imu::ImuNoiseDensities& densities, BiasModel model, double bias_drift_inflation) {
  if (!(bias_drift_inflation >= 0.0)) {
    throw std::invalid_argument("EskfNoise::from_imu: bias_drift_inflation must not be negative (got " +
                                std::to_string(bias_drift_inflation) + ")");
  }
  EskfNoise noise;
  noise.gyro_white = densities.gyro.white_noise_density;
  noise.accel_white = densities.accel.white_noise_density;
  noise.gyro_bias_drift = drift_density(densities.gyro) * bias_drift_inflation;
  noise.accel_bias_drift = drift_density(densities.accel) * bias_drift_inflation;
  noise.gyro_bias_correlation_time_s = densities.gyro.bias_correlation_time_s;
  noise.accel_bias_correlation_time_s = densities.accel.bias_correlation_time_s;
  noise.bias_model = model;
  return noise;
}

EskfOptions EskfOptions::from_imu(const imu::ImuNoiseDensities& densities) {
  EskfOptions options;
  options.noise = EskfNoise::from_imu(densities);
  options.initial.gyro_bias_sigma = densities.gyro.bias_instability_sigma;
  options.initial.accel_bias_sigma = densities.accel.bias_instability_sigma;
  return options;
}

double bank_drift_density(const imu::TriadNoiseDensities& triad, const imu::TriadSpec& spec) {
  const int n = spec.bias_instability_processes;
  double gm = 0.0;
  if (n >= 1 && triad.bias_instability_sigma > 0.0 && spec.bias_instability_tau_min > 0.0) {
    const double sigma_i2 = triad.bias_instability_sigma * triad.bias_instability_sigma / n;
    for (int i = 0; i < n; ++i) {
      gm += 2.0 * sigma_i2 /
            imu::gauss_markov_bank_tau(spec.bias_instability_tau_min, spec.bias_instability_tau_max, n, i);
    }
  }
  return std::sqrt(gm + triad.rate_random_walk * triad.rate_random_walk);
}

EskfOptions EskfOptions::from_imu(const imu::ImuNoiseDensities& densities, const imu::ImuSpec& spec) {
  EskfOptions options = from_imu(densities);
  options.noise.gyro_bias_drift = bank_drift_density(densities.gyro, spec.gyro);
  options.noise.accel_bias_drift = bank_drift_density(densities.accel, spec.accel);
  options.gyro_range_rad_s = spec.gyro.range;
  options.accel_range_m_s2 = spec.accel.range;
  // An uncalibrated unit's spread, for re-initializations (EskfReinitialization).
  constexpr double kTypicalHandRate = 1.0;  // rad/s
  options.reinitialization.gyro_bias_sigma =
      std::hypot(spec.gyro.turn_on_bias_sigma, spec.gyro.scale_factor_sigma * kTypicalHandRate);
  options.reinitialization.accel_bias_sigma =
      std::hypot(spec.accel.turn_on_bias_sigma, spec.accel.scale_factor_sigma * kStandardGravity);
  options.reinitialization.estimate_scale_factors = true;
  options.reinitialization.gyro_scale_sigma = spec.gyro.scale_factor_sigma;
  options.reinitialization.accel_scale_sigma = spec.accel.scale_factor_sigma;
  constexpr double kTypicalHandAngularAcceleration = 5.0;  // rad/s²
  options.reinitialization.gyro_bias_drift = spec.gyro.scale_factor_sigma * kTypicalHandAngularAcceleration;
  options.reinitialization.accel_bias_drift = spec.accel.scale_factor_sigma * kStandardGravity * kTypicalHandRate;
  return options;
}

}  // namespace tiptrack::fusion
