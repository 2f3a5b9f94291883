#pragma once
// One camera through Video4Linux2 (/dev/videoN): memory-mapped streaming of GREY (8-bit luminance), or YUYV of
// which the Y samples are kept, at the requested frame interval where the driver supports VIDIOC_S_PARM.
// Timestamps are the driver's buffer timestamps (CLOCK_MONOTONIC for most drivers), frame counting uses the
// buffer sequence numbers (a gap counts `dropped`), and a buffer flagged V4L2_BUF_FLAG_ERROR counts
// `incomplete`. V4L2 has no generic trigger: a software or hardware trigger is refused (kRejected).
#include "tiptrack/devices/camera_error.hpp"
#include "tiptrack/devices/camera_source.hpp"
#include "tiptrack/devices/frame_counter.hpp"

#include <string>
#include <vector>

namespace tiptrack::devices {

class V4l2Camera final : public CameraSource {
 public:
  /// Opens the node (CameraError kNotFound if it cannot be opened or is not a streaming capture device).
  explicit V4l2Camera(const std::string& device_path);
  ~V4l2Camera() override;
  V4l2Camera(const V4l2Camera&) = delete;
  V4l2Camera& operator=(const V4l2Camera&) = delete;

  const CameraIdentity& identity() const override { return identity_; }
  void prepare(const AcquisitionSettings& settings) override;
  void begin() override;
  void stop() noexcept override;
  bool acquiring() const override { return streaming_; }
  void software_trigger() override;
  bool next_frame(std::chrono::nanoseconds timeout, CameraFrame* out) override;
  CameraCounters counters() const override { return counters_; }

 private:
  struct Mapping {
    void* start = nullptr;
    std::size_t length = 0;
  };
  [[noreturn]] void fail(CameraErrorKind kind, const std::string& what, int error_number) const;
  void unmap() noexcept;

  std::string path_;
  int fd_ = -1;
  bool streaming_ = false;
  bool yuyv_ = false;
  int bytes_per_line_ = 0;
  std::vector<Mapping> buffers_;
  CameraIdentity identity_;
  FrameCounter frame_counter_ = FrameCounter::v4l2();
  CameraCounters counters_;
};

}  // namespace tiptrack::devices
