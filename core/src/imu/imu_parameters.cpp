// Drawing one unit's deterministic errors from a spec's unit-to-unit spreads.
#include "tiptrack/imu/imu_parameters.hpp"

#include "tiptrack/common/rotation.hpp"

#include <random>

namespace tiptrack::imu {

Mat3 TriadParameters::axis_map() const {
  // C_tb = C_bt^T with C_bt = exp([mounting×]) the triad axes expressed in body axes.
  const Mat3 triad_from_body = quat_from_rotvec(mounting).toRotationMatrix().transpose();
  return (Mat3::Identity() + non_orthogonality) * triad_from_body;
}

namespace {

class Draw {
 public:
  explicit Draw(std::uint64_t seed) : rng_(seed) {}
  double gaussian(double sigma) { return sigma * normal_(rng_); }
  Vec3 gaussian3(double sigma) { return Vec3(gaussian(sigma), gaussian(sigma), gaussian(sigma)); }
  double uniform(double bound) { return bound * (2.0 * uniform_(rng_) - 1.0); }

 private:
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
  std::uniform_real_distribution<double> uniform_{0.0, 1.0};
};

TriadParameters draw_triad(const TriadSpec& spec, Draw& draw) {
  TriadParameters p;
  p.turn_on_bias = draw.gaussian3(spec.turn_on_bias_sigma);
  p.scale_factor = draw.gaussian3(spec.scale_factor_sigma);
  p.asymmetry = draw.gaussian3(spec.asymmetry_sigma);
  // Nonlinearity bound ν (fraction of FS): the quadratic term n·u² reaches at most ν·FS at u = ±FS, so
  // |n| ≤ ν / FS.
  for (int i = 0; i < 3; ++i) p.nonlinearity[i] = draw.uniform(spec.nonlinearity_fraction_fs / spec.range);
  for (int row = 0; row < 3; ++row) {
    for (int col = 0; col < 3; ++col) {
      if (row != col) p.non_orthogonality(row, col) = draw.gaussian(spec.non_orthogonality_sigma);
    }
  }
  p.mounting = draw.gaussian3(spec.mounting_sigma);
  for (int k = 0; k < kThermalOrder; ++k) {
    p.bias_temperature.col(k) = draw.gaussian3(spec.bias_temperature_sigma[k]);
    p.scale_factor_temperature.col(k) = draw.gaussian3(spec.scale_factor_temperature_sigma[k]);
  }
  p.bias_hysteresis = draw.gaussian3(spec.bias_hysteresis_sigma);
  return p;
}

}  // namespace

ImuParameters draw_imu_parameters(const ImuSpec& spec, std::uint64_t seed) {
  Draw draw(seed);
  ImuParameters p;
  p.gyro = draw_triad(spec.gyro, draw);
  p.accel = draw_triad(spec.accel, draw);
  for (int row = 0; row < 3; ++row) {
    for (int col = 0; col < 3; ++col) p.g_sensitivity(row, col) = draw.gaussian(spec.g_sensitivity_sigma);
  }
  return p;
}

}  // namespace tiptrack::imu
