#pragma once
// Second-order IIR sections (biquads), designed by the bilinear transform with frequency pre-warping.
// Used for the sensors' own bandwidth (imu) and the thesis' band-pass pre-filter (nav, thesis §2.2.8).
//
// Analogue 2nd-order Butterworth prototypes (Q = 1/√2):
//   low-pass  H(s) = ω0² / (s² + (ω0/Q) s + ω0²),   high-pass H(s) = s² / (s² + (ω0/Q) s + ω0²).
// With K = tan(π f0 / fs) (pre-warped), the bilinear transform s → (2fs)(1 - z⁻¹)/(1 + z⁻¹) gives, with
// norm = 1 / (1 + K/Q + K²):
//   low-pass : b = [K², 2K², K²]·norm,  a1 = 2(K² - 1)·norm,  a2 = (1 - K/Q + K²)·norm
//   high-pass: b = [1, -2, 1]·norm,     a1, a2 as above.
// The section runs in transposed direct form II, which is numerically well behaved for these low ratios.
#include <Eigen/Core>
#include <cmath>
#include <stdexcept>

namespace tiptrack {

struct BiquadCoefficients {
  double b0 = 1.0, b1 = 0.0, b2 = 0.0, a1 = 0.0, a2 = 0.0;

  static BiquadCoefficients butterworth_lowpass(double cutoff_hz, double sample_rate_hz) {
    return butterworth(cutoff_hz, sample_rate_hz, /*highpass=*/false);
  }
  static BiquadCoefficients butterworth_highpass(double cutoff_hz, double sample_rate_hz) {
    return butterworth(cutoff_hz, sample_rate_hz, /*highpass=*/true);
  }

 private:
  static BiquadCoefficients butterworth(double cutoff_hz, double sample_rate_hz, bool highpass) {
    if (!(cutoff_hz > 0.0) || !(cutoff_hz < 0.5 * sample_rate_hz)) {
      throw std::invalid_argument("biquad cut-off must lie strictly between 0 and the Nyquist frequency");
    }
    constexpr double inverse_q = 1.4142135623730951;  // 1/Q = √2 for Butterworth
    const double k = std::tan(M_PI * cutoff_hz / sample_rate_hz);
    const double norm = 1.0 / (1.0 + k * inverse_q + k * k);
    BiquadCoefficients c;
    if (highpass) {
      c.b0 = norm;
      c.b1 = -2.0 * norm;
      c.b2 = norm;
    } else {
      c.b0 = k * k * norm;
      c.b1 = 2.0 * c.b0;
      c.b2 = c.b0;
    }
    c.a1 = 2.0 * (k * k - 1.0) * norm;
    c.a2 = (1.0 - k * inverse_q + k * k) * norm;
    return c;
  }
};

/// A biquad filtering N channels at once (e.g. the three axes of a triad), no allocation per sample.
template <int Channels>
class Biquad {
 public:
  using Vector = Eigen::Matrix<double, Channels, 1>;

  explicit Biquad(const BiquadCoefficients& c = {}) : c_(c) { reset(); }

  /// Reset the state as if the input had been `steady` forever (no start-up transient for a constant).
  void reset(const Vector& steady = Vector::Zero()) {
    const double dc_gain = (c_.b0 + c_.b1 + c_.b2) / (1.0 + c_.a1 + c_.a2);
    const Vector y = dc_gain * steady;
    s1_ = c_.b1 * steady - c_.a1 * y + (c_.b2 * steady - c_.a2 * y);
    s2_ = c_.b2 * steady - c_.a2 * y;
  }

  Vector step(const Vector& x) {
    const Vector y = c_.b0 * x + s1_;
    s1_ = c_.b1 * x - c_.a1 * y + s2_;
    s2_ = c_.b2 * x - c_.a2 * y;
    return y;
  }

  const BiquadCoefficients& coefficients() const { return c_; }

 private:
  BiquadCoefficients c_;
  Vector s1_, s2_;
};

}  // namespace tiptrack
