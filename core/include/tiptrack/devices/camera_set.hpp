#pragma once
// N cameras acquired together into timestamped frame sets with a bounded inter-camera skew
// (frame_set_assembler.hpp), whatever each camera's transport (camera_source.hpp).
//
// read_frame_set(timeout) polls the cameras whose queue is empty in turns of at most `poll_slice` (so that a
// silent camera does not keep the others' receive buffers from being drained), assembles, and returns false
// when no set was complete within the timeout. Each camera's own counters (complete, dropped, incomplete) and
// the set counters (sets, refused for skew) are kept.
#include "tiptrack/devices/camera_source.hpp"
#include "tiptrack/devices/frame_set_assembler.hpp"

#include <chrono>
#include <memory>
#include <vector>

namespace tiptrack::devices {

class CameraSet {
 public:
  /// Throws std::invalid_argument if `cameras` is empty or holds a null, or max_skew_ns < 0.
  CameraSet(std::vector<std::unique_ptr<CameraSource>> cameras, std::int64_t max_skew_ns,
            std::chrono::nanoseconds poll_slice = std::chrono::milliseconds(5));

  int size() const { return static_cast<int>(cameras_.size()); }
  CameraSource& camera(int index) { return *cameras_.at(static_cast<std::size_t>(index)); }
  const CameraSource& camera(int index) const { return *cameras_.at(static_cast<std::size_t>(index)); }

  /// Prepares every camera, then begins them all (on failure, all are stopped again and the error rethrown).
  void start(const AcquisitionSettings& settings);
  /// Stops every camera; never throws.
  void stop() noexcept;
  bool acquiring() const;
  /// Fires every camera's software trigger, camera 0 first.
  void software_trigger();
  /// The next frame set into *out; false if none was complete within `timeout`.
  bool read_frame_set(std::chrono::nanoseconds timeout, FrameSet* out);

  std::vector<CameraCounters> camera_counters() const;
  const AssemblerCounters& set_counters() const { return assembler_.counters(); }

 private:
  std::vector<std::unique_ptr<CameraSource>> cameras_;
  FrameSetAssembler assembler_;
  std::chrono::nanoseconds poll_slice_;
  CameraFrame scratch_;
};

}  // namespace tiptrack::devices
