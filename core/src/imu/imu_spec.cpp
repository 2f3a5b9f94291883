// YAML → ImuSpec: the one loader of IMU parameter sets. Engineering units in the file, SI in the struct;
// every field is required, unknown fields are rejected, and each error names file, field and value.
#include "tiptrack/imu/imu_spec.hpp"

#include "tiptrack/imu/gauss_markov.hpp"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <limits>
#include <set>
#include <sstream>

namespace tiptrack::imu {
namespace {

constexpr double kDegree = M_PI / 180.0;
constexpr double kMilliG = 1e-3 * kStandardGravity;
constexpr double kPpm = 1e-6;
constexpr double kInfinity = std::numeric_limits<double>::infinity();

/// Reads the fields of one YAML mapping, remembering which were used so that leftovers can be rejected.
class FieldReader {
 public:
  FieldReader(const YAML::Node& node, std::string file, std::string prefix)
      : node_(node), file_(std::move(file)), prefix_(std::move(prefix)) {
    if (!node_.IsMap()) fail(prefix_.empty() ? "<document>" : prefix_.substr(0, prefix_.size() - 1),
                             "must be a mapping of fields", describe(node_));
  }

  [[noreturn]] void fail(const std::string& field, const std::string& what, const std::string& value) const {
    std::ostringstream message;
    message << file_ << ": field '" << field << "' " << what << " (got " << value << ")";
    throw SpecError(message.str());
  }

  const YAML::Node child(const std::string& key) {
    used_.insert(key);
    const YAML::Node value = node_[key];
    if (!value.IsDefined() || value.IsNull()) fail(prefix_ + key, "is missing", "nothing");
    return value;
  }

  double number(const std::string& key, double lower, double upper, double to_si = 1.0) {
    return to_si * number_of(child(key), prefix_ + key, lower, upper);
  }

  int integer(const std::string& key, int lower, int upper) {
    const double value = number(key, lower, upper);
    if (value != std::floor(value)) fail(prefix_ + key, "must be an integer", describe(node_[key]));
    return static_cast<int>(value);
  }

  std::string text(const std::string& key) {
    const YAML::Node value = child(key);
    if (!value.IsScalar()) fail(prefix_ + key, "must be a string", describe(value));
    return value.as<std::string>();
  }

  /// A list of 0..kThermalOrder non-negative numbers (polynomial coefficients of ΔT^1, ΔT^2, ...).
  std::array<double, kThermalOrder> coefficients(const std::string& key, double to_si) {
    const YAML::Node value = child(key);
    if (!value.IsSequence() || value.size() > static_cast<std::size_t>(kThermalOrder)) {
      fail(prefix_ + key, "must be a list of at most 3 coefficients (of ΔT, ΔT², ΔT³)", describe(value));
    }
    std::array<double, kThermalOrder> result{};
    for (std::size_t i = 0; i < value.size(); ++i) {
      result[i] = to_si * number_of(value[i], prefix_ + key + "[" + std::to_string(i) + "]", 0.0, kInfinity);
    }
    return result;
  }

  std::string field_name(const std::string& key) const { return prefix_ + key; }

  FieldReader section(const std::string& key) { return FieldReader(child(key), file_, prefix_ + key + "."); }

  void reject_unknown() const {
    for (const auto& entry : node_) {
      const std::string key = entry.first.as<std::string>();
      if (used_.count(key) == 0) fail(prefix_ + key, "is not a known field", describe(entry.second));
    }
  }

 private:
  static std::string describe(const YAML::Node& value) {
    if (value.IsScalar()) return "'" + value.Scalar() + "'";
    if (value.IsSequence()) return "a list";
    if (value.IsMap()) return "a mapping";
    return "nothing";
  }

  double number_of(const YAML::Node& value, const std::string& field, double lower, double upper) const {
    double result = 0.0;
    if (!value.IsScalar() || !YAML::convert<double>::decode(value, result)) {
      fail(field, "must be a number", describe(value));
    }
    if (!std::isfinite(result) || result < lower || result > upper) {
      std::ostringstream range;
      range << "must be a finite number in [" << lower << ", " << upper << "]";
      fail(field, range.str(), describe(value));
    }
    return result;
  }

  YAML::Node node_;
  std::string file_;
  std::string prefix_;
  std::set<std::string> used_;
};

/// Engineering-unit names and factors to SI for one triad's fields.
struct TriadUnits {
  const char* range;  double range_to_si;
  const char* white;  double white_to_si;
  const char* instability;
  const char* rrw;    double rrw_to_si;
  const char* turn_on;
  const char* bias_temperature;
  const char* hysteresis;
  double signal_to_si;  ///< °/s or mg → SI
};

constexpr TriadUnits kGyroUnits{"range_dps", kDegree, "arw_deg_per_sqrt_h", kDegree / 60.0,
                                "bias_instability_dps", "rrw_dps_per_sqrt_s", kDegree,
                                "turn_on_bias_dps", "bias_temperature_dps_per_c",
                                "bias_hysteresis_dps_per_c_per_s", kDegree};
constexpr TriadUnits kAccelUnits{"range_g", kStandardGravity, "vrw_mg_per_sqrt_hz", kMilliG,
                                 "bias_instability_mg", "rrw_mg_per_sqrt_s", kMilliG,
                                 "turn_on_bias_mg", "bias_temperature_mg_per_c",
                                 "bias_hysteresis_mg_per_c_per_s", kMilliG};

TriadSpec read_triad(FieldReader& reader, const TriadUnits& units) {
  TriadSpec t;
  t.range = reader.number(units.range, 1e-9, kInfinity, units.range_to_si);
  t.resolution_bits = reader.integer("resolution_bits", 0, 32);
  t.bandwidth_hz = reader.number("bandwidth_hz", 0.0, kInfinity);
  t.white_noise = {reader.number(units.white, 0.0, kInfinity, units.white_to_si), NoiseKind::kContinuousDensity};
  t.bias_instability = reader.number(units.instability, 0.0, kInfinity, units.signal_to_si);
  t.bias_instability_tau_min = reader.number("bias_instability_tau_min_s", 1e-6, kInfinity);
  t.bias_instability_tau_max = reader.number("bias_instability_tau_max_s", 1e-6, kInfinity);
  if (t.bias_instability_tau_max < t.bias_instability_tau_min) {
    reader.fail(reader.field_name("bias_instability_tau_max_s"), "must not be below bias_instability_tau_min_s",
                std::to_string(t.bias_instability_tau_max));
  }
  t.bias_instability_processes = reader.integer("bias_instability_processes", 1, 16);
  // Equal σ per process, chosen so that the bank's ADEV floor equals the Allan convention's 0.664·B.
  const double peak = gauss_markov_bank_adev_peak(t.bias_instability_tau_min, t.bias_instability_tau_max,
                                                  t.bias_instability_processes);
  t.gauss_markov_sigma = {0.664 * t.bias_instability / peak, NoiseKind::kPerSample};
  for (int i = 0; i < t.bias_instability_processes; ++i) {
    t.gauss_markov_tau.push_back(gauss_markov_bank_tau(t.bias_instability_tau_min, t.bias_instability_tau_max,
                                                       t.bias_instability_processes, i));
  }
  t.rate_random_walk = {reader.number(units.rrw, 0.0, kInfinity, units.rrw_to_si), NoiseKind::kContinuousDensity};
  t.turn_on_bias_sigma = reader.number(units.turn_on, 0.0, kInfinity, units.signal_to_si);
  t.scale_factor_sigma = reader.number("scale_factor_ppm", 0.0, 1e5, kPpm);
  t.nonlinearity_fraction_fs = reader.number("nonlinearity_pct_fs", 0.0, 10.0, 0.01);
  t.asymmetry_sigma = reader.number("asymmetry_ppm", 0.0, 1e5, kPpm);
  t.non_orthogonality_sigma = reader.number("non_orthogonality_deg", 0.0, 10.0, kDegree);
  t.mounting_sigma = reader.number("mounting_deg", 0.0, 10.0, kDegree);
  t.bias_temperature_sigma = reader.coefficients(units.bias_temperature, units.signal_to_si);
  t.scale_factor_temperature_sigma = reader.coefficients("scale_factor_temperature_ppm_per_c", kPpm);
  t.bias_hysteresis_sigma = reader.number(units.hysteresis, 0.0, kInfinity, units.signal_to_si);
  return t;
}

}  // namespace

double gauss_markov_bank_adev_peak(double tau_min, double tau_max, int processes) {
  // Grid search in log τ over the bank's span (the peak of the sum lies within [τ_min, 4 τ_max]), then a
  // golden-section refinement; the curve is smooth and unimodal near its maximum.
  auto bank_adev = [&](double tau) {
    double variance = 0.0;
    for (int i = 0; i < processes; ++i) {
      const double a = gauss_markov_unit_adev(tau, gauss_markov_bank_tau(tau_min, tau_max, processes, i));
      variance += a * a;
    }
    return std::sqrt(variance);
  };
  const double lo = std::log(0.5 * tau_min), hi = std::log(8.0 * tau_max);
  constexpr int kGrid = 400;
  int best = 0;
  double best_value = 0.0;
  for (int i = 0; i <= kGrid; ++i) {
    const double value = bank_adev(std::exp(lo + (hi - lo) * i / kGrid));
    if (value > best_value) { best_value = value; best = i; }
  }
  double a = lo + (hi - lo) * std::max(0, best - 1) / kGrid, b = lo + (hi - lo) * std::min(kGrid, best + 1) / kGrid;
  const double golden = 0.5 * (std::sqrt(5.0) - 1.0);
  for (int iteration = 0; iteration < 60; ++iteration) {
    const double c = b - golden * (b - a), d = a + golden * (b - a);
    if (bank_adev(std::exp(c)) > bank_adev(std::exp(d))) b = d; else a = c;
  }
  return std::max(best_value, bank_adev(std::exp(0.5 * (a + b))));
}

ImuSpec load_imu_spec(const std::string& yaml_path) {
  YAML::Node document;
  try {
    document = YAML::LoadFile(yaml_path);
  } catch (const YAML::BadFile&) {
    throw SpecError(yaml_path + ": cannot open the IMU parameter file");
  } catch (const YAML::Exception& error) {
    throw SpecError(yaml_path + ": malformed YAML: " + error.what());
  }
  ImuSpec spec;
  spec.source_path = yaml_path;
  try {
    FieldReader top(document, yaml_path, "");
    spec.name = top.text("name");
    top.text("description");
    spec.sample_rate_hz = top.number("sample_rate_hz", 1e-3, 1e6);
    spec.sample_jitter_sigma_s = top.number("sample_jitter_us", 0.0, 1e6, 1e-6);
    spec.reference_temperature_c = top.number("reference_temperature_c", -273.15, 1000.0);
    spec.thermal_lag_time_constant_s = top.number("thermal_lag_time_constant_s", 0.0, kInfinity);
    FieldReader gyro = top.section("gyro");
    spec.gyro = read_triad(gyro, kGyroUnits);
    spec.g_sensitivity_sigma = gyro.number("g_sensitivity_dps_per_g", 0.0, kInfinity, kDegree / kStandardGravity);
    gyro.reject_unknown();
    FieldReader accel = top.section("accel");
    spec.accel = read_triad(accel, kAccelUnits);
    accel.reject_unknown();
    top.reject_unknown();
  } catch (const YAML::Exception& error) {
    throw SpecError(yaml_path + ": malformed YAML: " + error.what());
  }
  return spec;
}

}  // namespace tiptrack::imu
