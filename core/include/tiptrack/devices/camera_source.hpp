#pragma once
// One camera's acquisition, whatever the transport (Aravis: GigE Vision, USB3 Vision, the in-process fake;
// V4L2). A CameraSet drives N of them.
#include "tiptrack/devices/camera_frame.hpp"

#include <chrono>
#include <string>

namespace tiptrack::devices {

enum class TriggerMode {
  kFreeRun,   ///< the camera's own frame rate
  kSoftware,  ///< one frame per software_trigger()
  kHardware,  ///< one frame per edge on AcquisitionSettings::trigger_line
};

struct AcquisitionSettings {
  double frame_rate_hz = 20.0;    ///< free-run rate; ignored when triggered
  double exposure_us = 5000.0;    ///< ≤ 0 leaves the camera's exposure as it is
  TriggerMode trigger = TriggerMode::kFreeRun;
  std::string trigger_line = "Line0";
  int buffer_count = 8;           ///< receive buffers per camera

  /// Throws std::invalid_argument naming the bad field.
  void validate() const;
};

class CameraSource {
 public:
  virtual ~CameraSource() = default;
  virtual const CameraIdentity& identity() const = 0;
  /// Configures Mono8, exposure, rate or trigger and the receive buffers, without acquiring yet (throws
  /// CameraError). A set prepares every camera first, then begins them all, so that no camera fills its
  /// buffers while the others are still being configured.
  virtual void prepare(const AcquisitionSettings& settings) = 0;
  /// Starts acquiring (after prepare).
  virtual void begin() = 0;
  void start(const AcquisitionSettings& settings) {
    prepare(settings);
    begin();
  }
  /// Stops acquiring; never throws (safe state for teardown).
  virtual void stop() noexcept = 0;
  virtual bool acquiring() const = 0;
  /// Fires the software trigger (CameraError kRejected if the camera has none or is not in software mode).
  virtual void software_trigger() = 0;
  /// The next complete frame into *out (its pixels buffer is reused), waiting at most `timeout`; false if none
  /// came. Incomplete buffers and frame-counter gaps met on the way are counted, not returned.
  virtual bool next_frame(std::chrono::nanoseconds timeout, CameraFrame* out) = 0;
  virtual CameraCounters counters() const = 0;
};

}  // namespace tiptrack::devices
