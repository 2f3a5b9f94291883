// Loading IMU parameter sets: unit conversion to SI, the GM bank's σ, and errors that name file/field/value.
#include "tiptrack/imu/gauss_markov.hpp"
#include "tiptrack/imu/imu_spec.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>

using namespace tiptrack;
using namespace tiptrack::imu;

namespace {

const std::string kGx1 = std::string(TIPTRACK_DATA_DIR) + "/imu_specs/3dm-gx1.yaml";
constexpr double kDeg = M_PI / 180.0;

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

/// The shipped 3dm-gx1 file with one textual substitution, written to a temporary file.
std::string variant(const std::string& from, const std::string& to, const std::string& name) {
  std::string text = read_text(kGx1);
  const auto at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  text.replace(at, from.size(), to);
  const std::string path = ::testing::TempDir() + name + ".yaml";
  std::ofstream(path) << text;
  return path;
}

std::string error_of(const std::string& path) {
  try {
    load_imu_spec(path);
  } catch (const SpecError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(ImuSpec, LoadsThe3dmGx1InSi) {
  const ImuSpec s = load_imu_spec(kGx1);
  EXPECT_EQ(s.name, "3dm-gx1");
  EXPECT_DOUBLE_EQ(s.sample_rate_hz, 100.0);
  EXPECT_NEAR(s.gyro.range, 300.0 * kDeg, 1e-12);
  EXPECT_NEAR(s.gyro.white_noise.value, 3.5 * kDeg / 60.0, 1e-15);  // °/√h → rad/s/√Hz
  EXPECT_EQ(s.gyro.white_noise.kind, NoiseKind::kContinuousDensity);
  EXPECT_NEAR(s.accel.white_noise.value, 0.4e-3 * kStandardGravity, 1e-15);  // mg/√Hz → m/s²/√Hz
  EXPECT_NEAR(s.accel.range, 5.0 * kStandardGravity, 1e-12);
  EXPECT_NEAR(s.gyro.scale_factor_sigma, 5e-3, 1e-15);
  EXPECT_NEAR(s.gyro.nonlinearity_fraction_fs, 2e-3, 1e-15);
  EXPECT_NEAR(s.gyro.non_orthogonality_sigma, 0.2 * kDeg, 1e-15);
  EXPECT_NEAR(s.g_sensitivity_sigma, 0.01 * kDeg / kStandardGravity, 1e-15);
  EXPECT_NEAR(s.sample_jitter_sigma_s, 50e-6, 1e-15);
  EXPECT_EQ(s.gyro.resolution_bits, 16);
  EXPECT_EQ(s.gyro.gauss_markov_tau.size(), 5u);
  EXPECT_NEAR(s.gyro.gauss_markov_tau.front(), 10.0, 1e-12);
  EXPECT_NEAR(s.gyro.gauss_markov_tau.back(), 1000.0, 1e-9);
  EXPECT_EQ(s.gyro.gauss_markov_sigma.kind, NoiseKind::kPerSample);
  EXPECT_NEAR(s.gyro.bias_temperature_sigma[1], 1e-4 * kDeg, 1e-18);
  EXPECT_EQ(s.gyro.bias_temperature_sigma[2], 0.0);
  EXPECT_NEAR(effective_bandwidth_hz(s.accel.bandwidth_hz, s.sample_rate_hz), 45.0, 1e-12);
  EXPECT_NEAR(effective_bandwidth_hz(s.gyro.bandwidth_hz, s.sample_rate_hz), 30.0, 1e-12);
}

TEST(ImuSpec, GaussMarkovSigmaPutsTheBankFloorAt0664B) {
  const ImuSpec s = load_imu_spec(kGx1);
  // Evaluate the bank's ADEV on a fine grid: its maximum must be 0.664·B.
  double peak = 0.0;
  for (double log_tau = 0.0; log_tau < 4.0; log_tau += 1e-3) {
    double variance = 0.0;
    for (double t : s.gyro.gauss_markov_tau) {
      const double a = s.gyro.gauss_markov_sigma.value * gauss_markov_unit_adev(std::pow(10.0, log_tau), t);
      variance += a * a;
    }
    peak = std::max(peak, std::sqrt(variance));
  }
  EXPECT_NEAR(peak / (0.664 * s.gyro.bias_instability), 1.0, 1e-5);
}

TEST(ImuSpec, SingleGaussMarkovAdevPeaksAt06174SigmaAt1893T) {
  EXPECT_NEAR(gauss_markov_bank_adev_peak(100.0, 100.0, 1), 0.6174, 1e-4);
  // The peak location: the curve at 1.893·T is the maximum to within the flatness of the top.
  EXPECT_NEAR(gauss_markov_unit_adev(189.3, 100.0), gauss_markov_bank_adev_peak(100.0, 100.0, 1), 1e-6);
  EXPECT_LT(gauss_markov_unit_adev(150.0, 100.0), gauss_markov_unit_adev(189.3, 100.0));
  EXPECT_LT(gauss_markov_unit_adev(250.0, 100.0), gauss_markov_unit_adev(189.3, 100.0));
}

TEST(ImuSpec, IdealLoads) {
  const ImuSpec s = load_imu_spec(std::string(TIPTRACK_DATA_DIR) + "/imu_specs/ideal.yaml");
  EXPECT_EQ(s.gyro.white_noise.value, 0.0);
  EXPECT_EQ(s.gyro.resolution_bits, 0);
}

TEST(ImuSpec, ErrorsNameFileFieldAndValue) {
  const std::string unknown = variant("  mounting_deg: 0.1   ", "  mounting_deg: 0.1\n  mounting_degs: 3 ", "unknown");
  std::string message = error_of(unknown);
  EXPECT_NE(message.find(unknown), std::string::npos) << message;
  EXPECT_NE(message.find("gyro.mounting_degs"), std::string::npos) << message;
  EXPECT_NE(message.find("'3'"), std::string::npos) << message;

  const std::string missing = variant("  arw_deg_per_sqrt_h: 3.5", "", "missing");
  message = error_of(missing);
  EXPECT_NE(message.find("gyro.arw_deg_per_sqrt_h"), std::string::npos) << message;
  EXPECT_NE(message.find("missing"), std::string::npos) << message;

  const std::string negative = variant("vrw_mg_per_sqrt_hz: 0.4", "vrw_mg_per_sqrt_hz: -0.4", "negative");
  message = error_of(negative);
  EXPECT_NE(message.find("accel.vrw_mg_per_sqrt_hz"), std::string::npos) << message;
  EXPECT_NE(message.find("-0.4"), std::string::npos) << message;

  const std::string text = variant("range_g: 5", "range_g: five", "text");
  message = error_of(text);
  EXPECT_NE(message.find("accel.range_g"), std::string::npos) << message;
  EXPECT_NE(message.find("five"), std::string::npos) << message;

  const std::string bits = variant("resolution_bits: 16", "resolution_bits: 15.5", "bits");
  EXPECT_NE(error_of(bits).find("gyro.resolution_bits"), std::string::npos) << error_of(bits);

  const std::string malformed = variant("gyro:", "gyro: [unclosed", "malformed");
  message = error_of(malformed);
  EXPECT_NE(message.find(malformed), std::string::npos) << message;
  EXPECT_NE(message.find("malformed YAML"), std::string::npos) << message;

  EXPECT_NE(error_of("/nonexistent/imu.yaml").find("/nonexistent/imu.yaml"), std::string::npos);
}
