#include "tiptrack/fusion/sim_trial_options.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace tiptrack::trial {

namespace {

template <class T>
[[noreturn]] void fail(const char* field, const T& value, const char* requirement) {
  std::ostringstream message;
  message << "SimTrialOptions." << field << " " << requirement << " (got " << value << ")";
  throw std::invalid_argument(message.str());
}

}  // namespace

void SimTrialOptions::validate(std::size_t camera_count) const {
  if (rig != "thesis") fail("rig", rig, "must be 'thesis'");
  if (!(duration_s > 0.0)) fail("duration_s", duration_s, "must be positive");
  if (!(camera_fps > 0.0) || camera_fps > imu_rate_hz) fail("camera_fps", camera_fps, "must be in (0, imu_rate_hz]");
  if (!(imu_rate_hz > 0.0)) fail("imu_rate_hz", imu_rate_hz, "must be positive");
  if (!(camera_latency_s >= 0.0) || camera_latency_s > 1.0) fail("camera_latency_s", camera_latency_s, "must be in [0, 1]");
  if (!(camera_phase_s >= 0.0)) fail("camera_phase_s", camera_phase_s, "must not be negative");
  if (!(min_pixel_sigma_px > 0.0)) fail("min_pixel_sigma_px", min_pixel_sigma_px, "must be positive");
  if (!(initial_position_sigma_m > 0.0)) fail("initial_position_sigma_m", initial_position_sigma_m, "must be positive");
  if (!(initial_velocity_sigma_m_s > 0.0)) fail("initial_velocity_sigma_m_s", initial_velocity_sigma_m_s, "must be positive");
  if (!(initial_attitude_sigma_rad > 0.0)) fail("initial_attitude_sigma_rad", initial_attitude_sigma_rad, "must be positive");
  if (!(std::abs(gyro_calibration_scale_error) < 0.5)) {
    fail("gyro_calibration_scale_error", gyro_calibration_scale_error, "must be in (-0.5, 0.5)");
  }
  if (!(std::abs(accel_calibration_scale_error) < 0.5)) {
    fail("accel_calibration_scale_error", accel_calibration_scale_error, "must be in (-0.5, 0.5)");
  }
  for (const CameraOcclusion& o : occlusions) {
    if (o.camera < 0 || o.camera >= static_cast<int>(camera_count)) {
      fail("occlusions.camera", o.camera, "must name a camera of the rig (0-based)");
    }
    if (!(o.start_s >= 0.0) || !(o.end_s > o.start_s)) {
      std::ostringstream value;
      value << o.start_s << "-" << o.end_s << " s";
      fail("occlusions", value.str(), "must satisfy 0 <= start < end");
    }
  }
  render.validate();
}

}  // namespace tiptrack::trial
