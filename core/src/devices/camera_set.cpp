#include "tiptrack/devices/camera_set.hpp"

#include <algorithm>
#include <stdexcept>

namespace tiptrack::devices {

namespace {
int checked_size(const std::vector<std::unique_ptr<CameraSource>>& cameras) {
  if (cameras.empty()) throw std::invalid_argument("CameraSet cameras must not be empty");
  for (const auto& c : cameras)
    if (!c) throw std::invalid_argument("CameraSet cameras must not hold a null camera");
  return static_cast<int>(cameras.size());
}
}  // namespace

CameraSet::CameraSet(std::vector<std::unique_ptr<CameraSource>> cameras, std::int64_t max_skew_ns,
                     std::chrono::nanoseconds poll_slice)
    : assembler_(checked_size(cameras), max_skew_ns), poll_slice_(poll_slice) {
  cameras_ = std::move(cameras);
  if (poll_slice_.count() <= 0) throw std::invalid_argument("CameraSet poll_slice must be > 0");
}

void CameraSet::start(const AcquisitionSettings& settings) {
  settings.validate();
  assembler_.clear();
  try {
    for (auto& c : cameras_) c->prepare(settings);
    for (auto& c : cameras_) c->begin();
  } catch (...) {
    stop();
    throw;
  }
}

void CameraSet::stop() noexcept {
  for (auto& c : cameras_) c->stop();
}

bool CameraSet::acquiring() const {
  return std::any_of(cameras_.begin(), cameras_.end(), [](const auto& c) { return c->acquiring(); });
}

void CameraSet::software_trigger() {
  for (auto& c : cameras_) c->software_trigger();
}

bool CameraSet::read_frame_set(std::chrono::nanoseconds timeout, FrameSet* out) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    if (assembler_.pop(out)) return true;
    const auto now = std::chrono::steady_clock::now();
    if (now >= end) return false;
    const auto left = std::chrono::duration_cast<std::chrono::nanoseconds>(end - now);
    for (int i = 0; i < size(); ++i) {
      // A camera that already has a frame queued is only drained (no wait), so that its receive buffers keep
      // flowing while another camera is late; the assembler's bounded queue then discards its oldest.
      const auto wait = assembler_.empty(i) ? std::min(left, poll_slice_) : std::chrono::nanoseconds(0);
      if (cameras_[static_cast<std::size_t>(i)]->next_frame(wait, &scratch_)) {
        scratch_.camera = i;
        assembler_.push(std::move(scratch_));
        scratch_ = CameraFrame{};
      }
    }
  }
}

std::vector<CameraCounters> CameraSet::camera_counters() const {
  std::vector<CameraCounters> out;
  out.reserve(cameras_.size());
  for (const auto& c : cameras_) out.push_back(c->counters());
  return out;
}

}  // namespace tiptrack::devices
