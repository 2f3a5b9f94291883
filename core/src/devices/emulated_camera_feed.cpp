#include "tiptrack/devices/emulated_camera_feed.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string>

namespace tiptrack::devices {

EmulatedCameraFeed::EmulatedCameraFeed(int width, int height, std::size_t queue_depth) : width_(width), height_(height) {
  if (width < 1 || height < 1)
    throw std::invalid_argument("EmulatedCameraFeed width/height must be >= 1, got " + std::to_string(width) + "x" + std::to_string(height));
  if (queue_depth < 1) throw std::invalid_argument("EmulatedCameraFeed queue_depth must be >= 1");
  ring_.resize(queue_depth);
  for (Slot& slot : ring_) slot.pixels.resize(static_cast<std::size_t>(width) * static_cast<std::size_t>(height));
}

void EmulatedCameraFeed::publish(std::int64_t t_ns, const std::uint8_t* pixels, std::size_t stride) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (size_ == ring_.size()) {  // full: the oldest goes
      head_ = (head_ + 1) % ring_.size();
      --size_;
      ++counters_.overruns;
    }
    Slot& slot = ring_[(head_ + size_) % ring_.size()];
    slot.t_ns = t_ns;
    const std::size_t row = static_cast<std::size_t>(width_);
    for (int v = 0; v < height_; ++v) std::memcpy(slot.pixels.data() + row * static_cast<std::size_t>(v), pixels + stride * static_cast<std::size_t>(v), row);
    ++size_;
    ++counters_.published;
  }
  published_.notify_all();
}

Emission EmulatedCameraFeed::take(std::chrono::nanoseconds wait, std::uint8_t* dst, int dst_width, int dst_height) {
  Emission emission;
  std::unique_lock<std::mutex> lock(mutex_);
  if (!published_.wait_for(lock, wait, [this] { return size_ > 0 || closed_; }) || size_ == 0) {
    ++counters_.stalls;
    return emission;
  }
  const Slot& slot = ring_[head_];
  const int w = std::min(dst_width, width_), h = std::min(dst_height, height_);
  for (int v = 0; v < dst_height; ++v) {
    std::uint8_t* row = dst + static_cast<std::size_t>(v) * static_cast<std::size_t>(dst_width);
    if (v < h) {
      std::memcpy(row, slot.pixels.data() + static_cast<std::size_t>(v) * static_cast<std::size_t>(width_), static_cast<std::size_t>(w));
      if (dst_width > w) std::memset(row + w, 0, static_cast<std::size_t>(dst_width - w));
    } else {
      std::memset(row, 0, static_cast<std::size_t>(dst_width));
    }
  }
  emission.have_frame = true;
  emission.t_ns = slot.t_ns;
  head_ = (head_ + 1) % ring_.size();
  --size_;
  ++counters_.emitted;
  if (drop_pending_ > 0) {
    --drop_pending_;
    emission.packet_loss_ratio = 1.0;
    ++counters_.fault_dropped;
  } else if (lossy_pending_ != 0) {
    if (lossy_pending_ > 0) --lossy_pending_;
    emission.packet_loss_ratio = loss_ratio_;
    ++counters_.fault_lossy;
  }
  return emission;
}

void EmulatedCameraFeed::drop_frames(int count) {
  if (count < 1) throw std::invalid_argument("drop_frames count must be >= 1, got " + std::to_string(count));
  std::lock_guard<std::mutex> lock(mutex_);
  drop_pending_ += count;
}

void EmulatedCameraFeed::lose_packets(double ratio, int frames) {
  if (!(std::isfinite(ratio) && ratio > 0 && ratio <= 1))
    throw std::invalid_argument("lose_packets ratio must be in (0, 1], got " + std::to_string(ratio));
  if (frames == 0 || frames < -1) throw std::invalid_argument("lose_packets frames must be >= 1 or -1 (until cleared)");
  std::lock_guard<std::mutex> lock(mutex_);
  loss_ratio_ = ratio;
  lossy_pending_ = frames;
}

void EmulatedCameraFeed::clear_faults() {
  std::lock_guard<std::mutex> lock(mutex_);
  drop_pending_ = 0;
  lossy_pending_ = 0;
  loss_ratio_ = 0.0;
}

std::size_t EmulatedCameraFeed::queued() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return size_;
}

void EmulatedCameraFeed::discard_queued() {
  std::lock_guard<std::mutex> lock(mutex_);
  counters_.discarded += size_;
  head_ = 0;
  size_ = 0;
}

void EmulatedCameraFeed::close() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    closed_ = true;
  }
  published_.notify_all();
}

FeedCounters EmulatedCameraFeed::counters() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return counters_;
}

}  // namespace tiptrack::devices
