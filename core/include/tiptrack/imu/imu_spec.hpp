#pragma once
// ImuSpec: what an IMU parameter set (YAML, rig/tiptrack/data/imu_specs/*.yaml) says, converted once to SI at load.
//
// The model it parameterises is the thesis' eq. 2.1-2.4 (measured = M·true + bias + noise, with a bias random
// walk, scale factors on the diagonal of M/N and misalignments off it), extended with the MEMS error terms
// listed in imu_error_model.hpp. Per-unit (deterministic) errors are given as unit-to-unit spreads (1σ,
// zero mean; the nonlinearity as a bound); a concrete unit is drawn from them by draw_imu_parameters().
//
// SI inside: rad/s, m/s², s, Hz, °C. Noise parameters carry their kind (continuous density or per-sample).
#include "tiptrack/common/types.hpp"

#include <array>
#include <stdexcept>
#include <string>
#include <vector>

namespace tiptrack::imu {

/// A malformed parameter set: the message names the file, the field and the offending value.
class SpecError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// How a noise parameter is to be read.
enum class NoiseKind {
  kContinuousDensity,  ///< a one-sided PSD amplitude: white rate noise in (rad/s)/√Hz, random walk in (rad/s)/√s
  kPerSample,          ///< a standard deviation of one sample (e.g. a process σ), in the signal's unit
};

struct NoiseParameter {
  double value = 0.0;
  NoiseKind kind = NoiseKind::kContinuousDensity;
};

/// Highest power of (T - T_ref) in the thermal polynomials.
inline constexpr int kThermalOrder = 3;

/// One sensor triad (gyro or accelerometer). Units: rad/s for the gyro, m/s² for the accelerometer ("[u]").
struct TriadSpec {
  double range = 0.0;            ///< full scale ±range, [u]
  int resolution_bits = 0;       ///< A/D resolution over ±range; 0 = no quantization
  double bandwidth_hz = 0.0;     ///< -3 dB of the 2nd-order Butterworth low-pass; 0 = unlimited. Applied at
                                 ///< the output rate, so capped at 0.45·sample rate (effective_bandwidth_hz)

  NoiseParameter white_noise;        ///< ARW/VRW, continuous density [u]/√Hz
  double bias_instability = 0.0;     ///< B of the Allan convention: ADEV floor = 0.664·B, [u]
  double bias_instability_tau_min = 0.0;  ///< shortest correlation time of the Gauss–Markov bank, s
  double bias_instability_tau_max = 0.0;  ///< longest correlation time, s
  int bias_instability_processes = 1;     ///< number of first-order GM processes in the bank
  NoiseParameter gauss_markov_sigma{0.0, NoiseKind::kPerSample};  ///< σ of EACH GM process (derived), [u]
  std::vector<double> gauss_markov_tau;  ///< the bank's correlation times (derived), s
  NoiseParameter rate_random_walk;   ///< RRW (bias random walk, thesis eq. 2.1 ḃ = η), density [u]/√s

  double turn_on_bias_sigma = 0.0;       ///< [u], 1σ unit-to-unit
  double scale_factor_sigma = 0.0;       ///< dimensionless (ppm·1e-6), 1σ
  double nonlinearity_fraction_fs = 0.0; ///< bound: quadratic term reaches this·range at full scale
  double asymmetry_sigma = 0.0;          ///< dimensionless, 1σ: SF differs by ±this for ± inputs
  double non_orthogonality_sigma = 0.0;  ///< rad, 1σ, each of the six off-diagonal terms
  double mounting_sigma = 0.0;           ///< rad, 1σ, each of the three triad-to-body angles
  std::array<double, kThermalOrder> bias_temperature_sigma{};  ///< [u]/°C^k, 1σ per axis, k = 1..3
  std::array<double, kThermalOrder> scale_factor_temperature_sigma{};  ///< 1/°C^k, 1σ
  double bias_hysteresis_sigma = 0.0;    ///< [u] per (°C/s) of sensor temperature rate, 1σ
};

/// The low-pass cut-off the model can realise at the output rate: a digital filter needs f_c < f_s/2, so a
/// data-sheet bandwidth at or above 0.45·f_s (e.g. the 3DM-GX1 accelerometers' 50 Hz at 100 Hz) is capped
/// there. (The interval average itself is a sinc low-pass with −3 dB at 0.443·f_s.) 0 = no filter.
inline double effective_bandwidth_hz(double bandwidth_hz, double sample_rate_hz) {
  return bandwidth_hz <= 0.0 ? 0.0 : (bandwidth_hz < 0.45 * sample_rate_hz ? bandwidth_hz : 0.45 * sample_rate_hz);
}

struct ImuSpec {
  std::string name;
  std::string source_path;
  double sample_rate_hz = 100.0;
  double sample_jitter_sigma_s = 0.0;     ///< 1σ of the sample instants about the nominal grid
  double reference_temperature_c = 25.0;  ///< T_ref of the thermal polynomials
  double thermal_lag_time_constant_s = 0.0;  ///< sensor temperature lags the case (first order); 0 = none
  TriadSpec gyro;
  TriadSpec accel;
  double g_sensitivity_sigma = 0.0;       ///< gyro (rad/s)/(m/s²), 1σ per element of the 3×3 matrix
};

/// Load and validate a YAML parameter set; throws SpecError naming file, field and value.
ImuSpec load_imu_spec(const std::string& yaml_path);

/// Max over τ of the ADEV of a bank of n equal-σ (σ = 1) first-order GM processes with correlation times
/// log-spaced over [tau_min, tau_max]. For one process this is 0.6174 (at τ = 1.893·T); see gauss_markov.hpp.
double gauss_markov_bank_adev_peak(double tau_min, double tau_max, int processes);

}  // namespace tiptrack::imu
