#pragma once
// The thesis' band-pass pre-filter (thesis §2.2.8, Fig. 9): per sensor channel, a 2nd-order Butterworth
// high-pass at 0.5 Hz cascaded with a 2nd-order Butterworth low-pass at 2 Hz, run on the rates and specific
// forces derived from the increments (ω = Δθ/dt, f = Δv/dt), which are then turned back into increments.
//
// This is the thesis' choice, kept as an OPTION (off by default). Know what it does before switching it on:
//  - the 2 Hz low-pass removes physiological tremor (2.5–17 Hz) but also any genuine motion above 2 Hz;
//  - the 0.5 Hz high-pass removes the sensor biases, but equally the gravity reaction in the accelerometers
//    (a constant −g_b at rest), every slow rotation and every slow translation. A navigator fed with filtered
//    data must therefore not add g_n (Strapdown does that for you when the option is on) and it cannot
//    follow motion slower than ~0.5 Hz: the filtered output of a held, tilted tool is zero, not its attitude.
#include "tiptrack/common/biquad.hpp"
#include "tiptrack/common/types.hpp"

namespace tiptrack::nav {

struct PrefilterOptions {
  bool enabled = false;
  double highpass_hz = 0.5;  ///< thesis §2.2.8
  double lowpass_hz = 2.0;   ///< thesis §2.2.8
};

/// Band-pass (HP then LP) on the three gyro and three accelerometer channels. No allocation per sample.
class BandPassPrefilter {
 public:
  /// Throws std::invalid_argument if a cut-off is not strictly between 0 and the Nyquist frequency.
  BandPassPrefilter(double sample_rate_hz, double highpass_hz = 0.5, double lowpass_hz = 2.0);

  /// Filter one rate and one specific-force sample (rad/s, m/s²).
  void step(const Vec3& angular_rate, const Vec3& specific_force, Vec3& filtered_rate, Vec3& filtered_force);

  /// Filter an increment: rates/forces from Δθ/dt and Δv/dt, filtered, multiplied back by dt.
  ImuIncrement apply(const ImuIncrement& increment);

  /// Zero state (as if the input had been zero forever).
  void reset();

  double sample_rate_hz() const { return sample_rate_hz_; }

 private:
  double sample_rate_hz_;
  Biquad<3> gyro_highpass_, gyro_lowpass_, accel_highpass_, accel_lowpass_;
};

}  // namespace tiptrack::nav
