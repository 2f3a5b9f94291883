#pragma once
// ImuErrorModel: the IMU measurement model, run forward (measure, for the emulator), inverted (correct, what
// applying a calibration does) and summarised (noise_densities, for the filter).
//
// Per triad, for the interval-average input x (rate ω or specific force f, body axes) over one interval Δt
// (thesis eq. 2.1–2.3 generalised):
//   u   = (I + N_o) · C_tb · x                         misalignment: six non-orthogonality terms N_o (the
//                                                      off-diagonals of M/N) and the mounting rotation C_tb
//   s_i = (1 + k_i + k_T,i(T) ± a_i) u_i + n_i u_i²    scale factor: linear k, thermal k_T, asymmetry ±a
//                                                      (sign of u_i), quadratic nonlinearity n
//   y   = s + G·f (gyro only: g-sensitivity) + b_0 + b_T(T) + h·dT/dt + b_GM + b_RW + w
//   y   → 2nd-order Butterworth low-pass (bandwidth) → clamp to ±range → round to the LSB (2·range/2^bits)
//   output Δ = y·Δt.
// b_T(T) = Σ_k c_k (T - T_ref)^k, k_T(T) = Σ_k s_k (T - T_ref)^k; T is the sensor temperature, which follows
// the case temperature through a first-order lag (exact for a case temperature constant over Δt):
//   T ← T + (T_case - T)(1 - e^{-Δt/τ_th}),  dT/dt = ΔT/Δt over the interval.
// b_GM is the bank of first-order Gauss–Markov processes (gauss_markov.hpp), b_RW the rate random walk
// (thesis eq. 2.1 ḃ = η): b_RW ← b_RW + K √Δt ν, and w white noise of density N: per-sample σ = N/√Δt.
#include "tiptrack/common/biquad.hpp"
#include "tiptrack/common/types.hpp"
#include "tiptrack/imu/error_switches.hpp"
#include "tiptrack/imu/imu_parameters.hpp"
#include "tiptrack/imu/imu_spec.hpp"

#include <array>
#include <cstdint>
#include <random>

namespace tiptrack::imu {

/// Noise description for a filter, SI, continuous: white density [u]/√Hz, bias instability as one equivalent
/// GM process (σ of the whole bank, its geometric-mean correlation time), rate random walk [u]/√s.
struct TriadNoiseDensities {
  double white_noise_density = 0.0;
  double bias_instability = 0.0;        ///< B of the Allan convention
  double bias_instability_sigma = 0.0;  ///< stationary std of the GM bank
  double bias_correlation_time_s = 0.0;
  double rate_random_walk = 0.0;
};
struct ImuNoiseDensities {
  TriadNoiseDensities gyro;
  TriadNoiseDensities accel;
};

class ImuErrorModel {
 public:
  /// Maximum number of GM processes in a bias-instability bank (fixed so that the state lives in place).
  static constexpr int kMaxGaussMarkov = 16;

  ImuErrorModel(const ImuSpec& spec, const ImuParameters& parameters, const ErrorSwitches& switches,
                std::uint64_t seed);

  /// Apply the error model to one exact increment (Δθ, Δv over truth.dt). Returns the measured increment;
  /// its temperature_c is the sensor's (lagged) temperature. The first call starts the sensor at the case
  /// temperature and the filters in steady state on the first input.
  ImuIncrement measure(const ImuIncrement& truth, double case_temperature_c);

  /// Invert the deterministic and thermal model (as enabled by the switches) for a measured increment, with
  /// the sensor temperature rate of the interval (for the hysteresis term).
  ImuIncrement correct(const ImuIncrement& measured, double temperature_rate_c_per_s) const;
  /// As above with the temperature rate of the last measure() call (the round trip correct(measure(x))).
  ImuIncrement correct(const ImuIncrement& measured) const {
    return correct(measured, sensor_temperature_rate_);
  }

  ImuNoiseDensities noise_densities() const;

  // Truth back door (for the emulator and tests).
  Vec3 true_gyro_bias() const { return gyro_.current_bias; }    ///< total additive bias of the last sample
  Vec3 true_accel_bias() const { return accel_.current_bias; }
  double sensor_temperature_c() const { return sensor_temperature_c_; }
  double sensor_temperature_rate() const { return sensor_temperature_rate_; }

  const ImuParameters& parameters() const { return parameters_; }  ///< as drawn (before the switches)
  const ImuSpec& spec() const { return spec_; }
  const ErrorSwitches& switches() const { return switches_; }
  double sample_jitter_sigma() const { return spec_.sample_jitter_sigma_s; }

 private:
  struct TriadState {
    TriadParameters effective;  ///< parameters with the switches applied
    Mat3 axis_map = Mat3::Identity();
    Mat3 axis_map_inverse = Mat3::Identity();
    int gm_count = 0;
    std::array<double, kMaxGaussMarkov> gm_tau{};
    double gm_sigma = 0.0;
    std::array<Vec3, kMaxGaussMarkov> gm_state{};
    Vec3 random_walk = Vec3::Zero();
    Vec3 current_bias = Vec3::Zero();
    Biquad<3> lowpass;
    bool filtered = false;
    double range = 0.0;
    double lsb = 0.0;  ///< 0 = no quantization
    double white_density = 0.0;
    double rrw_density = 0.0;
  };

  void init_triad(TriadState& state, const TriadSpec& triad, const TriadParameters& parameters) const;
  Vec3 apply_triad(TriadState& state, const Vec3& input, const Vec3& extra_rate, double dt, bool first);
  Vec3 deterministic_bias(const TriadState& state, double delta_t, double temperature_rate) const;
  static Vec3 scale(const TriadParameters& p, const Vec3& u, double delta_t);
  static Vec3 unscale(const TriadParameters& p, const Vec3& s, double delta_t);
  double thermal_delta(double temperature_c) const;

  ImuSpec spec_;
  ImuParameters parameters_;
  ErrorSwitches switches_;
  Mat3 g_sensitivity_ = Mat3::Zero();
  TriadState gyro_;
  TriadState accel_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
  bool started_ = false;
  double sensor_temperature_c_ = 25.0;
  double sensor_temperature_rate_ = 0.0;
};

}  // namespace tiptrack::imu
