#include "tiptrack/nav/prefilter.hpp"

namespace tiptrack::nav {

BandPassPrefilter::BandPassPrefilter(double sample_rate_hz, double highpass_hz, double lowpass_hz)
    : sample_rate_hz_(sample_rate_hz),
      gyro_highpass_(BiquadCoefficients::butterworth_highpass(highpass_hz, sample_rate_hz)),
      gyro_lowpass_(BiquadCoefficients::butterworth_lowpass(lowpass_hz, sample_rate_hz)),
      accel_highpass_(gyro_highpass_.coefficients()),
      accel_lowpass_(gyro_lowpass_.coefficients()) {}

void BandPassPrefilter::step(const Vec3& angular_rate, const Vec3& specific_force, Vec3& filtered_rate,
                             Vec3& filtered_force) {
  filtered_rate = gyro_lowpass_.step(gyro_highpass_.step(angular_rate));
  filtered_force = accel_lowpass_.step(accel_highpass_.step(specific_force));
}

ImuIncrement BandPassPrefilter::apply(const ImuIncrement& increment) {
  ImuIncrement out = increment;
  if (!(increment.dt > 0.0)) return out;  // nothing to filter over an empty interval
  Vec3 rate, force;
  step(increment.delta_theta / increment.dt, increment.delta_velocity / increment.dt, rate, force);
  out.delta_theta = rate * increment.dt;
  out.delta_velocity = force * increment.dt;
  return out;
}

void BandPassPrefilter::reset() {
  gyro_highpass_.reset();
  gyro_lowpass_.reset();
  accel_highpass_.reset();
  accel_lowpass_.reset();
}

}  // namespace tiptrack::nav
