#pragma once
// Compensation of the IMU's known output low-pass (ImuErrorModel: each triad's rate / specific force passes a
// 2nd-order Butterworth at the spec's bandwidth, designed by the bilinear transform at the sample rate,
// common/biquad.hpp), so that a filter is driven by increments aligned in time with the motion.
//
// Why: the 3DM-GX1 gyro's 30 Hz Butterworth delays the rate by its group delay τ = √2/(2π f_c) = 7.5 ms at
// low frequency (accelerometer: 45 Hz, 5.0 ms). On hand-3d (up to ≈ 5 rad/s) an uncompensated 7.5 ms lag is
// an attitude error of ≈ 2° and, through the 0.15 m lever arm, ≈ 6 mm at the tip between camera frames — an
// error no white process noise describes, which drove the ESKF off on hand-3d.
//
// Derivation. The model's filter is H(z) = N(z⁻¹)/D(z⁻¹), N = b0 + b1 z⁻¹ + b2 z⁻², D = 1 + a1 z⁻¹ + a2 z⁻².
// Its exact inverse D/N has a double pole at z = −1 (N = b0 (1 + z⁻¹)²), so it cannot run. Instead we take
// the FIR C(z) = Σ_{i<M} c_i z⁻ⁱ (M = kCompensatorTaps = 5) that equals D/N to order M − 1 in frequency: with
// z⁻¹ = e^{−x}, x = s·h, a polynomial P(z⁻¹) = Σ p_i z⁻ⁱ expands as P = Σ_k x^k Σ_i p_i (−i)^k / k!; the
// series of D/N follows by series division, γ_k, and the taps solve the M×M system
//   Σ_i c_i (−i)^k / k! = γ_k,   k = 0 … M − 1,
// so that H·C = 1 + O(x^M): amplitude and delay of the motion are right to fourth order. For the 3DM-GX1
// gyro at 100 Hz (bilinear 30 Hz Butterworth, group delay 5.1 ms at low frequency) c = [2.326, −2.725,
// 2.149, −0.913, 0.163] and |H·C − 1| is < 1e-4 at 2 Hz, 0.03 % at 5 Hz, 0.9 % at 10 Hz, 12 % at 17 Hz (the
// top of the ±0.1° tremor band: < 0.03 mm at the tip); three taps (second order) leave 6.5 % at 10 Hz and
// 32 % at 17 Hz. The accelerometers (45 Hz cap, 1.1 ms) get [1.227, −0.414, 0.277, −0.109, 0.019].
// (test_sim_trial.cpp checks H·C against the model's biquad.)
// Noise: C(1) = 1/H(1) = 1, so the low-frequency density (what the angle / velocity random walk integrates)
// is unchanged, and Σ_k C·y telescopes to Σ y plus terms at the ends: the compensation adds a bounded jitter
// (of the order of the per-sample noise × h), no drift. Quantization and clipping act after the filter in the
// model and are amplified at most by |C(−1)| (8.3 for the gyro); saturation is checked by the filter on what
// it is given (compensated increments).
// Start: the model starts its filter in steady state on the first input, so the missing past increments are
// taken equal to the first one (no transient).
// No allocation: fixed-size state.
#include "tiptrack/common/biquad.hpp"
#include "tiptrack/common/types.hpp"
#include "tiptrack/imu/imu_spec.hpp"

#include <array>

namespace tiptrack::fusion {

inline constexpr int kCompensatorTaps = 5;
using CompensatorTaps = std::array<double, kCompensatorTaps>;

/// The FIR taps that invert a biquad to order kCompensatorTaps − 1 in frequency (see above).
CompensatorTaps inverse_taps(const BiquadCoefficients& coefficients);
/// Pass-through taps [1, 0, …].
CompensatorTaps identity_taps();

class ImuBandwidthCompensator {
 public:
  /// No compensation (pass-through).
  ImuBandwidthCompensator() = default;
  /// From the spec: the model's effective bandwidths (imu::effective_bandwidth_hz) at the spec's sample rate;
  /// a triad with bandwidth 0 (unlimited) passes through.
  explicit ImuBandwidthCompensator(const imu::ImuSpec& spec);
  ImuBandwidthCompensator(double gyro_bandwidth_hz, double accel_bandwidth_hz, double sample_rate_hz);

  /// Forget the past increments (the next one starts in steady state).
  void reset() { count_ = 0; }
  /// The compensated increment (Δθ, Δv; t_ns, dt and temperature unchanged).
  ImuIncrement compensate(const ImuIncrement& measured);

  const CompensatorTaps& gyro_taps() const { return gyro_taps_; }
  const CompensatorTaps& accel_taps() const { return accel_taps_; }

 private:
  CompensatorTaps gyro_taps_ = identity_taps();
  CompensatorTaps accel_taps_ = identity_taps();
  std::array<Vec3, kCompensatorTaps> theta_{};     // ring of the raw Δθ, newest at head_
  std::array<Vec3, kCompensatorTaps> velocity_{};
  int head_ = 0;
  int count_ = 0;
};

}  // namespace tiptrack::fusion
