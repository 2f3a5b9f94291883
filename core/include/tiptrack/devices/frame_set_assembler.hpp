#pragma once
// Frame-set assembly with a bounded inter-camera skew.
//
// Each camera's complete frames are queued in arrival order. A set is formed from the heads of all queues:
//   skew = max_i t_i − min_i t_i   over the heads.
// If skew ≤ max_skew_ns the heads are the set. Otherwise the candidate set is refused (counted), and every head
// older than (newest head − max_skew_ns) is discarded: such a frame can never be matched, since each other
// camera's later frames are later still. Assembly then retries, so a camera that lost a frame is realigned on
// the next set instead of pairing every later frame with the wrong partner.
// A queue holds at most `queue_depth` frames; pushing onto a full queue discards its oldest (counted as
// overflow: the reader is slower than the cameras).
#include "tiptrack/devices/camera_frame.hpp"

#include <cstdint>
#include <deque>
#include <vector>

namespace tiptrack::devices {

struct AssemblerCounters {
  std::uint64_t frame_sets = 0;        ///< sets handed out
  std::uint64_t refused_for_skew = 0;  ///< candidate sets refused because skew > bound
  std::uint64_t discarded_frames = 0;  ///< frames discarded while realigning after a refusal
  std::uint64_t overflowed = 0;        ///< frames discarded because a queue was full
};

class FrameSetAssembler {
 public:
  /// Throws std::invalid_argument unless cameras ≥ 1, max_skew_ns ≥ 0 and queue_depth ≥ 1.
  FrameSetAssembler(int cameras, std::int64_t max_skew_ns, std::size_t queue_depth = 8);

  int cameras() const { return static_cast<int>(queues_.size()); }
  std::int64_t max_skew_ns() const { return max_skew_ns_; }

  /// Queues a complete frame of camera frame.camera (throws std::invalid_argument if out of range).
  void push(CameraFrame&& frame);
  /// Forms the next set if every camera has a frame within the bound; false otherwise (frames stay queued).
  bool pop(FrameSet* out);
  /// Whether camera i has no queued frame.
  bool empty(int camera) const { return queues_.at(static_cast<std::size_t>(camera)).empty(); }
  void clear();

  const AssemblerCounters& counters() const { return counters_; }

 private:
  std::vector<std::deque<CameraFrame>> queues_;
  std::int64_t max_skew_ns_;
  std::size_t queue_depth_;
  AssemblerCounters counters_;
};

}  // namespace tiptrack::devices
