#include "tiptrack/devices/frame_set_assembler.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace tiptrack::devices {

FrameSetAssembler::FrameSetAssembler(int cameras, std::int64_t max_skew_ns, std::size_t queue_depth)
    : max_skew_ns_(max_skew_ns), queue_depth_(queue_depth) {
  if (cameras < 1) throw std::invalid_argument("FrameSetAssembler cameras must be >= 1, got " + std::to_string(cameras));
  if (max_skew_ns < 0) throw std::invalid_argument("FrameSetAssembler max_skew_ns must be >= 0, got " + std::to_string(max_skew_ns));
  if (queue_depth < 1) throw std::invalid_argument("FrameSetAssembler queue_depth must be >= 1");
  queues_.resize(static_cast<std::size_t>(cameras));
}

void FrameSetAssembler::push(CameraFrame&& frame) {
  if (frame.camera < 0 || frame.camera >= cameras())
    throw std::invalid_argument("FrameSetAssembler frame.camera out of range: " + std::to_string(frame.camera));
  auto& queue = queues_[static_cast<std::size_t>(frame.camera)];
  if (queue.size() >= queue_depth_) {
    queue.pop_front();
    ++counters_.overflowed;
  }
  queue.push_back(std::move(frame));
}

bool FrameSetAssembler::pop(FrameSet* out) {
  for (;;) {
    std::int64_t t_min = 0, t_max = 0;
    bool first = true;
    for (const auto& queue : queues_) {
      if (queue.empty()) return false;
      const std::int64_t t = queue.front().t_ns;
      t_min = first ? t : std::min(t_min, t);
      t_max = first ? t : std::max(t_max, t);
      first = false;
    }
    const std::int64_t skew = t_max - t_min;
    if (skew <= max_skew_ns_) {
      out->frames.resize(queues_.size());
      for (std::size_t i = 0; i < queues_.size(); ++i) {
        out->frames[i] = std::move(queues_[i].front());
        queues_[i].pop_front();
      }
      out->skew_ns = skew;
      ++counters_.frame_sets;
      return true;
    }
    ++counters_.refused_for_skew;
    const std::int64_t oldest_allowed = t_max - max_skew_ns_;
    for (auto& queue : queues_) {
      if (queue.front().t_ns < oldest_allowed) {
        queue.pop_front();
        ++counters_.discarded_frames;
      }
    }
  }
}

void FrameSetAssembler::clear() {
  for (auto& queue : queues_) queue.clear();
}

}  // namespace tiptrack::devices
