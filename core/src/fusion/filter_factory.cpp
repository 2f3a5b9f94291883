#include "tiptrack/fusion/filter_factory.hpp"

#include "tiptrack/fusion/eskf.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace tiptrack::fusion {

namespace {

double inflated(double white, double bias_sigma, double extra_sigma, double horizon, const char* triad) {
  if (!(white > 0.0)) {
    std::ostringstream message;
    message << "TipFilterSettings.imu_noise." << triad
            << ".white_noise_density must be positive (got " << white
            << "); set it from ImuErrorModel::noise_densities()";
    throw std::invalid_argument(message.str());
  }
  return std::sqrt(white * white + (bias_sigma * bias_sigma + extra_sigma * extra_sigma) * horizon);
}

}  // namespace

ThesisNoise thesis_noise_from_imu(const imu::ImuNoiseDensities& imu_noise, const ThesisNoiseInflation& inflation) {
  const auto non_negative = [](double value, const char* field) {
    if (!(value >= 0.0)) {
      std::ostringstream message;
      message << "ThesisNoiseInflation." << field << " must be non-negative (got " << value << ")";
      throw std::invalid_argument(message.str());
    }
  };
  non_negative(inflation.bias_horizon_s, "bias_horizon_s");
  non_negative(inflation.extra_gyro_bias_sigma, "extra_gyro_bias_sigma");
  non_negative(inflation.extra_accel_bias_sigma, "extra_accel_bias_sigma");
  ThesisNoise noise;
  noise.gyro_density = inflated(imu_noise.gyro.white_noise_density, imu_noise.gyro.bias_instability_sigma,
                                inflation.extra_gyro_bias_sigma, inflation.bias_horizon_s, "gyro");
  noise.accel_density = inflated(imu_noise.accel.white_noise_density, imu_noise.accel.bias_instability_sigma,
                                 inflation.extra_accel_bias_sigma, inflation.bias_horizon_s, "accel");
  return noise;
}

ThesisFilterOptions thesis_filter_options(const TipFilterSettings& s) {
  ThesisFilterOptions o;
  o.propagation = s.thesis_propagation;
  o.lever_arm_b = s.lever_arm_b;
  o.strapdown = s.strapdown;
  o.noise = thesis_noise_from_imu(s.imu_noise, s.thesis_noise_inflation);
  o.vision_velocity = s.vision_velocity;
  o.align_measurement_time = s.align_measurement_time;
  o.gate_nis_threshold = s.gate_nis_threshold;
  return o;
}

ThesisEkfOptions thesis_ekf_options(const TipFilterSettings& s, ThesisEkfMode mode) {
  ThesisEkfOptions o;
  o.mode = mode;
  o.filter = thesis_filter_options(s);
  o.continuous_noise = s.continuous_noise;
  o.continuous_hold_limit_s = s.continuous_hold_limit_s;
  return o;
}

ModifiedEkfOptions modified_ekf_options(const TipFilterSettings& s) {
  ModifiedEkfOptions o;
  o.filter = thesis_filter_options(s);
  o.measurement_noise_factor = s.modified_measurement_noise_factor;
  o.velocity_noise_factor = s.modified_velocity_noise_factor;
  return o;
}

SdinsOnlyOptions sdins_only_options(const TipFilterSettings& s) {
  SdinsOnlyOptions o;
  o.lever_arm_b = s.lever_arm_b;
  o.strapdown = s.strapdown;
  return o;
}

EskfOptions eskf_options(const TipFilterSettings& s) {
  if (!(s.imu_noise.gyro.white_noise_density > 0.0) || !(s.imu_noise.accel.white_noise_density > 0.0)) {
    throw std::invalid_argument(
        "TipFilterSettings.imu_noise must be set (white-noise densities positive) for eskf; set it from "
        "ImuErrorModel::noise_densities()");
  }
  if (!(s.eskf_bias_drift_inflation >= 0.0)) {
    throw std::invalid_argument("TipFilterSettings.eskf_bias_drift_inflation must not be negative (got " +
                                std::to_string(s.eskf_bias_drift_inflation) + ")");
  }
  EskfOptions o = s.imu_spec ? EskfOptions::from_imu(s.imu_noise, *s.imu_spec) : EskfOptions::from_imu(s.imu_noise);
  o.noise.gyro_bias_drift *= s.eskf_bias_drift_inflation;
  o.noise.accel_bias_drift *= s.eskf_bias_drift_inflation;
  o.lever_arm_b = s.lever_arm_b;
  o.strapdown = s.strapdown;
  if (s.gyro_range_rad_s > 0.0) o.gyro_range_rad_s = s.gyro_range_rad_s;
  if (s.accel_range_m_s2 > 0.0) o.accel_range_m_s2 = s.accel_range_m_s2;
  o.gate_probability = s.eskf_gate_probability;
  return o;
}

const std::vector<std::string>& builtin_tip_filter_names() {
  static const std::vector<std::string> names = {"continuous",  "switch",     "modified",
                                                 "vision-only", "sdins-only", "eskf"};
  return names;
}

TipFilterFactory::TipFilterFactory() {
  add("continuous", [](const TipFilterSettings& s) {
    return std::make_unique<ThesisEkf>(thesis_ekf_options(s, ThesisEkfMode::kContinuous));
  });
  add("switch", [](const TipFilterSettings& s) {
    return std::make_unique<ThesisEkf>(thesis_ekf_options(s, ThesisEkfMode::kSwitch));
  });
  add("modified", [](const TipFilterSettings& s) { return std::make_unique<ModifiedEkf>(modified_ekf_options(s)); });
  add("vision-only", [](const TipFilterSettings& s) { return std::make_unique<VisionOnlyFilter>(s.vision_only); });
  add("sdins-only", [](const TipFilterSettings& s) { return std::make_unique<SdinsOnlyFilter>(sdins_only_options(s)); });
  add("eskf", [](const TipFilterSettings& s) { return std::make_unique<Eskf>(eskf_options(s)); });
}

void TipFilterFactory::add(const std::string& name, TipFilterMaker maker) {
  if (name.empty()) throw std::invalid_argument("TipFilterFactory::add: name must not be empty");
  if (!maker) throw std::invalid_argument("TipFilterFactory::add: maker for '" + name + "' is empty");
  for (auto& entry : makers_) {
    if (entry.first == name) {
      entry.second = std::move(maker);
      return;
    }
  }
  makers_.emplace_back(name, std::move(maker));
}

bool TipFilterFactory::has(const std::string& name) const {
  for (const auto& entry : makers_) {
    if (entry.first == name) return true;
  }
  return false;
}

std::vector<std::string> TipFilterFactory::names() const {
  std::vector<std::string> out;
  out.reserve(makers_.size());
  for (const auto& entry : makers_) out.push_back(entry.first);
  return out;
}

std::unique_ptr<TipFilter> TipFilterFactory::make(const std::string& name, const TipFilterSettings& settings) const {
  for (const auto& entry : makers_) {
    if (entry.first == name) return entry.second(settings);
  }
  std::ostringstream message;
  message << "unknown filter '" << name << "'; valid names:";
  for (const auto& entry : makers_) message << ' ' << entry.first;
  throw std::invalid_argument(message.str());
}

std::unique_ptr<TipFilter> make_tip_filter(const std::string& name, const TipFilterSettings& settings) {
  return TipFilterFactory{}.make(name, settings);
}

}  // namespace tiptrack::fusion
