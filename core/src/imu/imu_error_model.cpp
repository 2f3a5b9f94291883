// The IMU error model: forward (measure), inverse (correct) and noise summary. See imu_error_model.hpp.
#include "tiptrack/imu/imu_error_model.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace tiptrack::imu {
namespace {

/// Σ_k c_k ΔT^k (k = 1..kThermalOrder) per axis.
Vec3 thermal_polynomial(const ThermalCoefficients& coefficients, double delta_t) {
  Vec3 result = Vec3::Zero();
  double power = 1.0;
  for (int k = 0; k < kThermalOrder; ++k) {
    power *= delta_t;
    result += coefficients.col(k) * power;
  }
  return result;
}

}  // namespace

ImuErrorModel::ImuErrorModel(const ImuSpec& spec, const ImuParameters& parameters, const ErrorSwitches& switches,
                             std::uint64_t seed)
    : spec_(spec), parameters_(parameters), switches_(switches), rng_(seed) {
  if (spec_.gyro.bias_instability_processes > kMaxGaussMarkov ||
      spec_.accel.bias_instability_processes > kMaxGaussMarkov) {
    throw std::invalid_argument("ImuErrorModel: at most 16 Gauss-Markov processes per triad");
  }
  init_triad(gyro_, spec_.gyro, parameters_.gyro);
  init_triad(accel_, spec_.accel, parameters_.accel);
  g_sensitivity_ = switches_.deterministic ? parameters_.g_sensitivity : Mat3::Zero();
  sensor_temperature_c_ = spec_.reference_temperature_c;
  // Start every GM process in its stationary distribution (a unit that has been on for a while).
  for (TriadState* state : {&gyro_, &accel_}) {
    for (int i = 0; i < state->gm_count; ++i) {
      state->gm_state[i] = state->gm_sigma * Vec3(normal_(rng_), normal_(rng_), normal_(rng_));
    }
  }
}

void ImuErrorModel::init_triad(TriadState& state, const TriadSpec& triad, const TriadParameters& parameters) const {
  TriadParameters& p = state.effective;
  p = parameters;
  if (!switches_.deterministic) {
    p.turn_on_bias.setZero();
    p.scale_factor.setZero();
    p.asymmetry.setZero();
    p.nonlinearity.setZero();
    p.non_orthogonality.setZero();
    p.mounting.setZero();
  }
  if (!switches_.thermal) {
    p.bias_temperature.setZero();
    p.scale_factor_temperature.setZero();
    p.bias_hysteresis.setZero();
  }
  state.axis_map = p.axis_map();
  state.axis_map_inverse = state.axis_map.inverse();
  state.gm_count = switches_.bias_drift ? triad.bias_instability_processes : 0;
  for (int i = 0; i < state.gm_count; ++i) state.gm_tau[i] = triad.gauss_markov_tau[i];
  state.gm_sigma = triad.gauss_markov_sigma.value;
  state.rrw_density = switches_.bias_drift ? triad.rate_random_walk.value : 0.0;
  state.white_density = switches_.white_noise ? triad.white_noise.value : 0.0;
  state.range = switches_.saturation ? triad.range : std::numeric_limits<double>::infinity();
  state.lsb = (switches_.quantization && triad.resolution_bits > 0)
                  ? 2.0 * triad.range / std::ldexp(1.0, triad.resolution_bits)
                  : 0.0;
  const double cutoff_hz = effective_bandwidth_hz(triad.bandwidth_hz, spec_.sample_rate_hz);
  state.filtered = switches_.bandwidth && cutoff_hz > 0.0;
  if (state.filtered) {
    state.lowpass = Biquad<3>(BiquadCoefficients::butterworth_lowpass(cutoff_hz, spec_.sample_rate_hz));
  }
}

double ImuErrorModel::thermal_delta(double temperature_c) const {
  return temperature_c - spec_.reference_temperature_c;
}

Vec3 ImuErrorModel::scale(const TriadParameters& p, const Vec3& u, double delta_t) {
  const Vec3 gain = Vec3::Ones() + p.scale_factor + thermal_polynomial(p.scale_factor_temperature, delta_t);
  Vec3 s;
  for (int i = 0; i < 3; ++i) {
    const double g = gain[i] + (u[i] >= 0.0 ? p.asymmetry[i] : -p.asymmetry[i]);
    s[i] = g * u[i] + p.nonlinearity[i] * u[i] * u[i];
  }
  return s;
}

Vec3 ImuErrorModel::unscale(const TriadParameters& p, const Vec3& s, double delta_t) {
  // Per axis, on the branch given by the sign of s (the map is monotone and s(0) = 0, so sign(u) = sign(s)):
  // n u² + g u - s = 0, root nearest s/g in the cancellation-free form u = 2s / (g + √(g² + 4 n s)).
  const Vec3 gain = Vec3::Ones() + p.scale_factor + thermal_polynomial(p.scale_factor_temperature, delta_t);
  Vec3 u;
  for (int i = 0; i < 3; ++i) {
    const double g = gain[i] + (s[i] >= 0.0 ? p.asymmetry[i] : -p.asymmetry[i]);
    const double discriminant = std::max(0.0, g * g + 4.0 * p.nonlinearity[i] * s[i]);
    u[i] = 2.0 * s[i] / (g + std::sqrt(discriminant));
  }
  return u;
}

Vec3 ImuErrorModel::deterministic_bias(const TriadState& state, double delta_t, double temperature_rate) const {
  const TriadParameters& p = state.effective;
  return p.turn_on_bias + thermal_polynomial(p.bias_temperature, delta_t) + p.bias_hysteresis * temperature_rate;
}

Vec3 ImuErrorModel::apply_triad(TriadState& state, const Vec3& input, const Vec3& extra_bias, double dt,
                                bool first) {
  const double delta_t = thermal_delta(sensor_temperature_c_);
  const Vec3 sensed = scale(state.effective, state.axis_map * input, delta_t);

  Vec3 drift = Vec3::Zero();
  for (int i = 0; i < state.gm_count; ++i) {
    // Exact discretisation of the first-order GM (gauss_markov.hpp).
    const double phi = std::exp(-dt / state.gm_tau[i]);
    const double drive = state.gm_sigma * std::sqrt(1.0 - phi * phi);
    state.gm_state[i] = phi * state.gm_state[i] + drive * Vec3(normal_(rng_), normal_(rng_), normal_(rng_));
    drift += state.gm_state[i];
  }
  if (state.rrw_density > 0.0) {
    state.random_walk += state.rrw_density * std::sqrt(dt) * Vec3(normal_(rng_), normal_(rng_), normal_(rng_));
  }
  state.current_bias = deterministic_bias(state, delta_t, sensor_temperature_rate_) + extra_bias + drift +
                       state.random_walk;

  Vec3 output = sensed + state.current_bias;
  if (state.white_density > 0.0) {
    // Interval average of white noise of density N: σ = N / √Δt (ADEV N/√τ).
    output += (state.white_density / std::sqrt(dt)) * Vec3(normal_(rng_), normal_(rng_), normal_(rng_));
  }
  if (state.filtered) {
    if (first) state.lowpass.reset(output);
    output = state.lowpass.step(output);
  }
  output = output.cwiseMax(-state.range).cwiseMin(state.range);
  if (state.lsb > 0.0) output = (output / state.lsb).array().round().matrix() * state.lsb;
  return output;
}

ImuIncrement ImuErrorModel::measure(const ImuIncrement& truth, double case_temperature_c) {
  const double dt = truth.dt;
  if (!(dt > 0.0)) throw std::invalid_argument("ImuErrorModel::measure: the interval dt must be positive");
  const bool first = !started_;
  if (first) {
    sensor_temperature_c_ = case_temperature_c;
    sensor_temperature_rate_ = 0.0;
    started_ = true;
  } else {
    const double tau = spec_.thermal_lag_time_constant_s;
    const double alpha = tau > 0.0 ? -std::expm1(-dt / tau) : 1.0;
    const double next = sensor_temperature_c_ + (case_temperature_c - sensor_temperature_c_) * alpha;
    sensor_temperature_rate_ = (next - sensor_temperature_c_) / dt;
    sensor_temperature_c_ = next;
  }
  const Vec3 rate = truth.delta_theta / dt;
  const Vec3 specific_force = truth.delta_velocity / dt;

  ImuIncrement measured;
  measured.t_ns = truth.t_ns;
  measured.dt = dt;
  measured.temperature_c = sensor_temperature_c_;
  measured.delta_velocity = apply_triad(accel_, specific_force, Vec3::Zero(), dt, first) * dt;
  measured.delta_theta = apply_triad(gyro_, rate, g_sensitivity_ * specific_force, dt, first) * dt;
  return measured;
}

ImuIncrement ImuErrorModel::correct(const ImuIncrement& measured, double temperature_rate_c_per_s) const {
  const double dt = measured.dt;
  if (!(dt > 0.0)) throw std::invalid_argument("ImuErrorModel::correct: the interval dt must be positive");
  const double delta_t = thermal_delta(measured.temperature_c);
  const Vec3 force_sensed = measured.delta_velocity / dt -
                            deterministic_bias(accel_, delta_t, temperature_rate_c_per_s);
  const Vec3 specific_force = accel_.axis_map_inverse * unscale(accel_.effective, force_sensed, delta_t);
  // The g-sensitivity acts on the true specific force, known here from the corrected accelerometer.
  const Vec3 rate_sensed = measured.delta_theta / dt -
                           deterministic_bias(gyro_, delta_t, temperature_rate_c_per_s) -
                           g_sensitivity_ * specific_force;
  const Vec3 rate = gyro_.axis_map_inverse * unscale(gyro_.effective, rate_sensed, delta_t);

  ImuIncrement corrected = measured;
  corrected.delta_velocity = specific_force * dt;
  corrected.delta_theta = rate * dt;
  return corrected;
}

ImuNoiseDensities ImuErrorModel::noise_densities() const {
  auto summarise = [](const TriadState& state, const TriadSpec& triad) {
    TriadNoiseDensities d;
    d.white_noise_density = state.white_density;
    if (state.gm_count > 0) {
      d.bias_instability = triad.bias_instability;
      d.bias_instability_sigma = state.gm_sigma * std::sqrt(static_cast<double>(state.gm_count));
      d.bias_correlation_time_s = std::sqrt(triad.bias_instability_tau_min * triad.bias_instability_tau_max);
    }
    d.rate_random_walk = state.rrw_density;
    return d;
  };
  return ImuNoiseDensities{summarise(gyro_, spec_.gyro), summarise(accel_, spec_.accel)};
}

}  // namespace tiptrack::imu
