// The IMU error model: round trip (correct(measure(x)) returns the truth), unit draws, each error group's effect.
#include "tiptrack/imu/imu_error_model.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <sstream>

using namespace tiptrack;
using namespace tiptrack::imu;

namespace {

ImuSpec gx1() { return load_imu_spec(std::string(TIPTRACK_DATA_DIR) + "/imu_specs/3dm-gx1.yaml"); }

ErrorSwitches deterministic_and_thermal() {
  ErrorSwitches s = ErrorSwitches::all_off();
  s.deterministic = true;
  s.thermal = true;
  return s;
}

ImuIncrement increment(const Vec3& rate, const Vec3& force, double dt) {
  ImuIncrement x;
  x.dt = dt;
  x.delta_theta = rate * dt;
  x.delta_velocity = force * dt;
  return x;
}

double relative_error(const Vec3& got, const Vec3& want) {
  return (got - want).norm() / std::max(want.norm(), 1e-300);
}

}  // namespace

TEST(ImuErrorModel, RoundTripWithNoiseOffIsExact) {
  const ImuSpec spec = gx1();
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  double worst = 0.0;
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    ImuParameters p = draw_imu_parameters(spec, seed);
    // Exaggerate the thermal and hysteresis terms so that they matter at the 1e-9 level.
    p.gyro.bias_hysteresis *= 100.0;
    ImuErrorModel model(spec, p, deterministic_and_thermal(), seed);
    double case_temperature = -20.0;
    for (int k = 0; k < 2000; ++k) {
      // Inputs over the whole range and both signs (the asymmetric, quadratic scale factor's branches).
      const Vec3 rate = spec.gyro.range * 0.9 * Vec3(unit(rng), unit(rng), unit(rng));
      const Vec3 force = spec.accel.range * 0.9 * Vec3(unit(rng), unit(rng), unit(rng));
      case_temperature += 0.05 * unit(rng) + 0.02;  // a drifting chamber: the lag and dT/dt are exercised
      const ImuIncrement truth = increment(rate, force, 0.01 * (1.0 + 0.1 * unit(rng)));
      const ImuIncrement measured = model.measure(truth, case_temperature);
      const ImuIncrement back = model.correct(measured);
      worst = std::max({worst, relative_error(back.delta_theta, truth.delta_theta),
                        relative_error(back.delta_velocity, truth.delta_velocity)});
      // The measurement differs from the truth by the modelled errors (the test is not vacuous).
      ASSERT_GT(relative_error(measured.delta_theta, truth.delta_theta), 1e-5);
    }
  }
  std::ostringstream worst_text;
  worst_text << worst;
  RecordProperty("worst_relative_error", worst_text.str());  // docs/benchmarks.md quotes it
  EXPECT_LT(worst, 1e-9);
}

TEST(ImuErrorModel, CorrectWithExplicitTemperatureRateMatchesLastMeasure) {
  const ImuSpec spec = gx1();
  ImuErrorModel model(spec, draw_imu_parameters(spec, 3), deterministic_and_thermal(), 3);
  model.measure(increment(Vec3(0.1, 0.2, 0.3), Vec3(0, 0, -9.8), 0.01), 25.0);
  const ImuIncrement m = model.measure(increment(Vec3(0.1, 0.2, 0.3), Vec3(0, 0, -9.8), 0.01), 40.0);
  EXPECT_GT(model.sensor_temperature_rate(), 0.0);
  const ImuIncrement a = model.correct(m);
  const ImuIncrement b = model.correct(m, model.sensor_temperature_rate());
  EXPECT_EQ(a.delta_theta, b.delta_theta);
}

TEST(ImuErrorModel, AllOffIsTheIdentity) {
  const ImuSpec spec = gx1();
  ImuErrorModel model(spec, draw_imu_parameters(spec, 1), ErrorSwitches::all_off(), 1);
  const ImuIncrement truth = increment(Vec3(0.3, -0.2, 0.1), Vec3(1.0, 2.0, -9.0), 0.01);
  const ImuIncrement m = model.measure(truth, 30.0);
  EXPECT_LT(relative_error(m.delta_theta, truth.delta_theta), 1e-15);
  EXPECT_LT(relative_error(m.delta_velocity, truth.delta_velocity), 1e-15);
}

TEST(ImuErrorModel, DrawsAreSeededAndDiffer) {
  const ImuSpec spec = gx1();
  const ImuParameters a = draw_imu_parameters(spec, 1), b = draw_imu_parameters(spec, 1),
                      c = draw_imu_parameters(spec, 2);
  EXPECT_EQ(a.gyro.turn_on_bias, b.gyro.turn_on_bias);
  EXPECT_EQ(a.accel.non_orthogonality, b.accel.non_orthogonality);
  EXPECT_NE(a.gyro.turn_on_bias, c.gyro.turn_on_bias);
  EXPECT_EQ(a.gyro.non_orthogonality.diagonal(), Vec3::Zero());
  // Nonlinearity stays within its bound: |n|·FS ≤ ν.
  EXPECT_LE(a.gyro.nonlinearity.cwiseAbs().maxCoeff() * spec.gyro.range, spec.gyro.nonlinearity_fraction_fs);
  EXPECT_EQ(ImuParameters::ideal().gyro.scale_factor, Vec3::Zero());
}

TEST(ImuErrorModel, WhiteNoisePerSampleSigmaIsDensityOverRootDt) {
  const ImuSpec spec = gx1();
  ErrorSwitches s = ErrorSwitches::all_off();
  s.white_noise = true;
  ImuErrorModel model(spec, ImuParameters::ideal(), s, 11);
  const int n = 20000;
  const double dt = 0.01;
  double sum_sq = 0.0;
  for (int k = 0; k < n; ++k) {
    const ImuIncrement m = model.measure(increment(Vec3::Zero(), Vec3::Zero(), dt), 25.0);
    sum_sq += (m.delta_theta / dt).squaredNorm();
  }
  const double sigma = std::sqrt(sum_sq / (3.0 * n));
  const double expected = spec.gyro.white_noise.value / std::sqrt(dt);
  // Relative std of a σ estimate from 3n samples is 1/√(6n) = 0.3 %; allow 5 of those.
  EXPECT_NEAR(sigma / expected, 1.0, 5.0 / std::sqrt(6.0 * n));
  EXPECT_NEAR(model.noise_densities().gyro.white_noise_density, spec.gyro.white_noise.value, 1e-18);
  EXPECT_EQ(model.noise_densities().gyro.rate_random_walk, 0.0);  // drift switched off
}

TEST(ImuErrorModel, SameSeedSameNoise) {
  const ImuSpec spec = gx1();
  ImuErrorModel a(spec, ImuParameters::ideal(), ErrorSwitches::all_on(), 5);
  ImuErrorModel b(spec, ImuParameters::ideal(), ErrorSwitches::all_on(), 5);
  ImuErrorModel c(spec, ImuParameters::ideal(), ErrorSwitches::all_on(), 6);
  const ImuIncrement x = increment(Vec3::Zero(), Vec3(0, 0, -kStandardGravity), 0.01);
  const ImuIncrement ma = a.measure(x, 25.0), mb = b.measure(x, 25.0), mc = c.measure(x, 25.0);
  EXPECT_EQ(ma.delta_theta, mb.delta_theta);
  EXPECT_NE(ma.delta_theta, mc.delta_theta);
}

TEST(ImuErrorModel, SaturationAndQuantization) {
  const ImuSpec spec = gx1();
  ErrorSwitches s = ErrorSwitches::all_off();
  s.saturation = true;
  s.quantization = true;
  ImuErrorModel model(spec, ImuParameters::ideal(), s, 1);
  const double dt = 0.01;
  const ImuIncrement m = model.measure(increment(Vec3(10.0, -10.0, 0.123456), Vec3(0.3, 0, -60.0), dt), 25.0);
  const Vec3 rate = m.delta_theta / dt;
  EXPECT_NEAR(rate.x(), spec.gyro.range, 1e-12);
  EXPECT_NEAR(rate.y(), -spec.gyro.range, 1e-12);
  const double lsb = 2.0 * spec.gyro.range / 65536.0;
  EXPECT_NEAR(lsb * 180.0 / M_PI, 0.0092, 1e-4);
  EXPECT_NEAR(rate.z() / lsb, std::round(rate.z() / lsb), 1e-6);
  EXPECT_LE(std::abs(rate.z() - 0.123456), 0.5 * lsb + 1e-15);
  EXPECT_NEAR(m.delta_velocity.z() / dt, -spec.accel.range, 1e-12);
}

TEST(ImuErrorModel, SensorTemperatureLagsTheCase) {
  const ImuSpec spec = gx1();
  ImuErrorModel model(spec, ImuParameters::ideal(), ErrorSwitches::all_off(), 1);
  const double dt = 0.01;
  const ImuIncrement x = increment(Vec3::Zero(), Vec3::Zero(), dt);
  model.measure(x, 20.0);  // the first sample starts the sensor at the case temperature
  EXPECT_DOUBLE_EQ(model.sensor_temperature_c(), 20.0);
  const int steps = static_cast<int>(std::round(spec.thermal_lag_time_constant_s / dt));
  ImuIncrement m;
  for (int k = 0; k < steps; ++k) m = model.measure(x, 30.0);
  // After one time constant of a 10 °C step: 1 - e^-1 of the way.
  EXPECT_NEAR(m.temperature_c, 20.0 + 10.0 * (1.0 - std::exp(-1.0)), 1e-9);
}

TEST(ImuErrorModel, BandwidthFilterPassesDcAndAttenuatesNyquist) {
  const ImuSpec spec = gx1();
  ErrorSwitches s = ErrorSwitches::all_off();
  s.bandwidth = true;
  ImuErrorModel model(spec, ImuParameters::ideal(), s, 1);
  const double dt = 0.01;
  double last_amplitude = 0.0;
  for (int k = 0; k < 400; ++k) {
    const double sign = (k % 2 == 0) ? 1.0 : -1.0;  // a 50 Hz (Nyquist) square wave around 1 rad/s
    const ImuIncrement m = model.measure(increment(Vec3::Constant(1.0 + sign), Vec3::Zero(), dt), 25.0);
    if (k > 300) last_amplitude = std::max(last_amplitude, std::abs(m.delta_theta.x() / dt - 1.0));
  }
  EXPECT_LT(last_amplitude, 1e-6);  // the bilinear Butterworth has a zero at Nyquist
}

TEST(ImuErrorModel, TrueBiasBackdoorTracksTheDrift) {
  const ImuSpec spec = gx1();
  ErrorSwitches s = ErrorSwitches::all_off();
  s.bias_drift = true;
  s.deterministic = true;
  const ImuParameters p = draw_imu_parameters(spec, 2);
  ImuErrorModel model(spec, p, s, 2);
  const ImuIncrement m = model.measure(increment(Vec3::Zero(), Vec3::Zero(), 0.01), 25.0);
  // With no noise and zero input, the measured rate is exactly the bias.
  EXPECT_LT((m.delta_theta / 0.01 - model.true_gyro_bias()).norm(), 1e-15);
  EXPECT_GT((model.true_gyro_bias() - p.gyro.turn_on_bias).norm(), 0.0);
}
