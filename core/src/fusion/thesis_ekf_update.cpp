#include "tiptrack/fusion/thesis_ekf_update.hpp"

#include <stdexcept>
#include <string>

namespace tiptrack::fusion {

namespace {
void require(bool ok, const char* where, const char* field, double value, const char* condition) {
  if (!ok) {
    throw std::invalid_argument(std::string(where) + "." + field + " must be " + condition + " (got " +
                                std::to_string(value) + ")");
  }
}
}  // namespace

void validate_thesis_filter_options(const ThesisFilterOptions& options, const char* where) {
  require(options.noise.gyro_density > 0.0, where, "noise.gyro_density", options.noise.gyro_density, "positive");
  require(options.noise.accel_density > 0.0, where, "noise.accel_density", options.noise.accel_density, "positive");
  require(options.vision_velocity.model_sigma_m_s >= 0.0, where, "vision_velocity.model_sigma_m_s",
          options.vision_velocity.model_sigma_m_s, "non-negative");
  require(options.vision_velocity.max_baseline_s > 0.0, where, "vision_velocity.max_baseline_s",
          options.vision_velocity.max_baseline_s, "positive");
  require(options.gate_nis_threshold >= 0.0, where, "gate_nis_threshold", options.gate_nis_threshold,
          "non-negative (0 = no gate)");
  require(options.strapdown.samples >= 2 && options.strapdown.samples <= nav::kMaxPreviousIntervals + 1, where,
          "strapdown.samples", options.strapdown.samples, "between 2 and 6");
}

}  // namespace tiptrack::fusion
