#pragma once
// Dropped-frame counting from a device's frame counter.
//
// A GigE Vision (GVSP 1.x) block id is 16 bits and skips 0: it runs 1, 2, …, 65535, 1, …; so the successor of
// id a is a % 65535 + 1 and the number of frames missing between consecutive ids a → b is
// (b − a − 1) mod 65535. A V4L2 sequence number is 32 bits and starts at 0 (modulus 2^32, zero allowed).
// A repeated or older id (b = a) counts nothing: it is reported as a repeat, not a negative gap.
#include <cstdint>

namespace tiptrack::devices {

class FrameCounter {
 public:
  /// `modulus`: number of distinct ids; `skips_zero`: ids run 1..modulus (GVSP) instead of 0..modulus−1.
  FrameCounter(std::uint64_t modulus, bool skips_zero);
  static FrameCounter gvsp() { return FrameCounter(65535, true); }
  static FrameCounter v4l2() { return FrameCounter(std::uint64_t(1) << 32, false); }

  /// Records id; returns how many frames are missing since the previous one (0 for the first id).
  std::uint64_t observe(std::uint64_t id);
  std::uint64_t repeats() const { return repeats_; }
  void reset() { has_previous_ = false; }

 private:
  std::uint64_t modulus_;
  bool skips_zero_;
  bool has_previous_ = false;
  std::uint64_t previous_ = 0;
  std::uint64_t repeats_ = 0;
};

}  // namespace tiptrack::devices
