#pragma once
// Dropped-frame counting from a device's frame counter.
//
// A GigE Vision (GVSP 1.x) block id is 16 bits and skips 0: it runs 1, 2, …, 65535, 1, …; so the successor of
// id a is a % 65535 + 1. A V4L2 sequence number is 32 bits and starts at 0 (modulus 2^32, zero allowed). Ids are
// compared as serial numbers (RFC 1982): with positions p = id (V4L2) or id − 1 (GVSP) and m the modulus, the
// step from the newest position a to b is d = (b − a) mod m.
//
// - 0 < d < m/2: b is newer; the d − 1 frames between them are missing (a gap).
// - d = 0: the same frame again, a repeat; it counts nothing.
// - d ≥ m/2: b is older than a, so it came late (a resend, a buffer handed back out of order). Within the last
//   kWindow positions the counter remembers which ids it has seen: a late id it had counted missing is no longer
//   missing; one it has seen is a repeat. Older than the window it is late and counts nothing.
//
// Counting an older id as a gap (as (b − a − 1) mod m would) reported a frame that arrived one place late as
// 65 534 dropped.
#include <cstdint>

namespace tiptrack::devices {

/// What one id changed in the count of missing frames.
struct FrameCountChange {
  std::uint64_t newly_missing = 0;  ///< frames of the gap before a newer id
  bool recovered = false;           ///< a frame counted missing has come late

  /// A running count of dropped frames with this change in it (a late frame is no longer dropped).
  std::uint64_t applied_to(std::uint64_t dropped) const {
    dropped += newly_missing;
    return recovered && dropped > 0 ? dropped - 1 : dropped;
  }
};

class FrameCounter {
 public:
  /// The number of positions before the newest whose arrival is remembered.
  static constexpr std::uint64_t kWindow = 64;

  /// `modulus`: number of distinct ids; `skips_zero`: ids run 1..modulus (GVSP) instead of 0..modulus−1.
  FrameCounter(std::uint64_t modulus, bool skips_zero);
  static FrameCounter gvsp() { return FrameCounter(65535, true); }
  static FrameCounter v4l2() { return FrameCounter(std::uint64_t(1) << 32, false); }

  /// Records id (the first after construction or reset() counts nothing).
  FrameCountChange observe(std::uint64_t id);
  std::uint64_t repeats() const { return repeats_; }
  std::uint64_t late() const { return late_; }  ///< ids older than the newest (recovered or not)
  void reset() { has_previous_ = false; }

 private:
  std::uint64_t modulus_;
  bool skips_zero_;
  bool has_previous_ = false;
  std::uint64_t previous_ = 0;  // the newest position
  std::uint64_t seen_ = 0;      // bit k: position previous_ − k has arrived (bit 0: previous_ itself)
  std::uint64_t repeats_ = 0;
  std::uint64_t late_ = 0;
};

}  // namespace tiptrack::devices
