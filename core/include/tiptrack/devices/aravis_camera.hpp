#pragma once
// One camera through Aravis: GigE Vision or USB3 Vision by device id or IP address, or the in-process fake
// device ("fake:<serial>", see emulated_gige_camera.hpp).
//
// start() configures Mono8 over the full sensor, the exposure, and either the free-run frame rate or the
// trigger (FrameStart, source Software or the hardware line), then creates the stream with buffer_count
// buffers and starts acquisition. next_frame() pops buffers with the remaining timeout: a buffer whose status
// is not SUCCESS (missing packets, timeout, size mismatch: lost GigE packets) or whose payload is shorter than
// width·height is counted `incomplete` and re-queued; a gap in the GVSP frame counter counts `dropped`.
// With a network namespace path, the device, its control heartbeat and its stream (sockets and threads) are
// created inside that namespace (network_namespace.hpp); the rest of the process stays outside.
// Aravis errors (GError, ARV_DEVICE_ERROR) become CameraError: TIMEOUT → kTimeout, NOT_FOUND/NOT_CONNECTED →
// kNotFound, PROTOCOL/TRANSFER → kProtocol, FEATURE_NOT_FOUND/WRONG_FEATURE/NOT_CONTROLLER and others →
// kRejected.
#include "tiptrack/devices/camera_source.hpp"
#include "tiptrack/devices/frame_counter.hpp"

#include <memory>
#include <string>

typedef struct _ArvCamera ArvCamera;
typedef struct _ArvStream ArvStream;

namespace tiptrack::devices {

class AravisCamera final : public CameraSource {
 public:
  /// Opens the camera (throws CameraError kNotFound if it does not answer).
  explicit AravisCamera(const std::string& id, const std::string& netns_path = "");
  ~AravisCamera() override;
  AravisCamera(const AravisCamera&) = delete;
  AravisCamera& operator=(const AravisCamera&) = delete;

  const CameraIdentity& identity() const override { return identity_; }
  void prepare(const AcquisitionSettings& settings) override;
  void begin() override;
  void stop() noexcept override;
  bool acquiring() const override { return stream_ != nullptr; }
  void software_trigger() override;
  bool next_frame(std::chrono::nanoseconds timeout, CameraFrame* out) override;
  CameraCounters counters() const override;
  /// Whether the camera offers `line` as a trigger source (a hardware trigger input).
  bool has_trigger_line(const std::string& line) const;

 private:
  std::string id_, netns_;
  ArvCamera* camera_ = nullptr;
  ArvStream* stream_ = nullptr;
  bool in_process_fake_ = false;
  std::shared_ptr<void> in_process_feed_;
  TriggerMode trigger_ = TriggerMode::kFreeRun;
  CameraIdentity identity_;
  FrameCounter frame_counter_ = FrameCounter::gvsp();
  CameraCounters counters_;
};

}  // namespace tiptrack::devices
