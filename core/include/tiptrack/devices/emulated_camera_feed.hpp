#pragma once
// The frames one emulated camera emits, and the faults injected into its emission.
//
// The world renders each camera's image at every camera frame instant of the simulated clock and publishes it
// here with that instant (ns) as timestamp. The camera's emitter (the Aravis fake camera's fill-pattern
// callback, emulated_gige_camera.hpp) takes the oldest published frame for each frame it sends, so every
// simulated frame is sent once, in order, stamped with simulated time. When the world is behind (no frame
// within the emitter's wait), the emitter's slot is a *stall*: the GigE camera loses that slot on the wire
// (the host sees a frame-counter gap), because re-sending an old image would give a duplicate timestamp.
// The queue holds `queue_depth` frames; publishing onto a full queue discards the oldest (counted: overruns,
// the host is not acquiring or is slower than the world).
//
// Faults (backdoor): drop_frames(n) loses the next n frames entirely (all their GVSP packets); lose_packets
// (ratio, frames) loses each GVSP packet of the next `frames` frames (−1: until cleared) with probability
// `ratio`, so those frames arrive incomplete unless the ratio is small.
#include <condition_variable>
#include <chrono>
#include <cstdint>
#include <mutex>
#include <vector>

namespace tiptrack::devices {

struct FeedCounters {
  std::uint64_t published = 0;
  std::uint64_t emitted = 0;        ///< frames handed to the emitter (including fault-dropped ones)
  std::uint64_t overruns = 0;
  std::uint64_t stalls = 0;
  std::uint64_t fault_dropped = 0;  ///< frames lost by drop_frames
  std::uint64_t fault_lossy = 0;    ///< frames sent with packet loss
  std::uint64_t discarded = 0;      ///< frames discarded unsent when the acquisition stopped
};

/// What the emitter does with the frame it took.
struct Emission {
  bool have_frame = false;          ///< false: stall (nothing published in time)
  std::int64_t t_ns = 0;
  double packet_loss_ratio = 0.0;   ///< 1.0: lose the whole frame
};

class EmulatedCameraFeed {
 public:
  /// Throws std::invalid_argument unless width, height ≥ 1 and queue_depth ≥ 1.
  EmulatedCameraFeed(int width, int height, std::size_t queue_depth = 4);

  int width() const { return width_; }
  int height() const { return height_; }

  /// Copies a width×height Mono8 image (rows `stride` bytes apart) stamped t_ns.
  void publish(std::int64_t t_ns, const std::uint8_t* pixels, std::size_t stride);

  /// For the emitter: waits up to `wait` for a frame, copies it into dst (dst_width×dst_height, the region the
  /// host configured; cropped or zero-padded if it differs) and says how to send it.
  Emission take(std::chrono::nanoseconds wait, std::uint8_t* dst, int dst_width, int dst_height);

  void drop_frames(int count);
  void lose_packets(double ratio, int frames);
  void clear_faults();
  /// Discards the frames not yet taken (counted: discarded) — a camera whose acquisition stops sends nothing it
  /// exposed before, so a restarted acquisition begins with new frames on every camera alike.
  void discard_queued();
  /// Wakes a waiting emitter and makes later takes return at once (teardown).
  void close();

  FeedCounters counters() const;
  /// Frames published and not yet taken by the emitter.
  std::size_t queued() const;

 private:
  struct Slot {
    std::int64_t t_ns = 0;
    std::vector<std::uint8_t> pixels;
  };
  int width_, height_;
  std::vector<Slot> ring_;
  std::size_t head_ = 0, size_ = 0;
  int drop_pending_ = 0;
  int lossy_pending_ = 0;            ///< frames left with loss; −1 = until cleared
  double loss_ratio_ = 0.0;
  bool closed_ = false;
  FeedCounters counters_;
  mutable std::mutex mutex_;
  std::condition_variable published_;
};

}  // namespace tiptrack::devices
