#include "tiptrack/devices/frame_counter.hpp"

#include <stdexcept>
#include <string>

namespace tiptrack::devices {

FrameCounter::FrameCounter(std::uint64_t modulus, bool skips_zero) : modulus_(modulus), skips_zero_(skips_zero) {
  if (modulus < 2) throw std::invalid_argument("FrameCounter modulus must be >= 2, got " + std::to_string(modulus));
}

std::uint64_t FrameCounter::observe(std::uint64_t id) {
  // Position in 0..modulus−1 (GVSP: id − 1).
  const std::uint64_t position = (skips_zero_ ? id - 1 : id) % modulus_;
  std::uint64_t missing = 0;
  if (has_previous_) {
    if (position == previous_) {
      ++repeats_;
    } else {
      missing = (position + modulus_ - previous_ - 1) % modulus_;
    }
  }
  previous_ = position;
  has_previous_ = true;
  return missing;
}

}  // namespace tiptrack::devices
