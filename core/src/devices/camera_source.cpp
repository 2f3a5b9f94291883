#include "tiptrack/devices/camera_source.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace tiptrack::devices {

void AcquisitionSettings::validate() const {
  if (!(std::isfinite(frame_rate_hz) && frame_rate_hz > 0))
    throw std::invalid_argument("AcquisitionSettings.frame_rate_hz must be > 0, got " + std::to_string(frame_rate_hz));
  if (!std::isfinite(exposure_us))
    throw std::invalid_argument("AcquisitionSettings.exposure_us must be finite");
  if (buffer_count < 2)
    throw std::invalid_argument("AcquisitionSettings.buffer_count must be >= 2, got " + std::to_string(buffer_count));
  if (trigger == TriggerMode::kHardware && trigger_line.empty())
    throw std::invalid_argument("AcquisitionSettings.trigger_line must name a line for a hardware trigger");
}

}  // namespace tiptrack::devices
