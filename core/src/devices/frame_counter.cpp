#include "tiptrack/devices/frame_counter.hpp"

#include <stdexcept>
#include <string>

namespace tiptrack::devices {

FrameCounter::FrameCounter(std::uint64_t modulus, bool skips_zero) : modulus_(modulus), skips_zero_(skips_zero) {
  if (modulus < 2) throw std::invalid_argument("FrameCounter modulus must be >= 2, got " + std::to_string(modulus));
}

FrameCountChange FrameCounter::observe(std::uint64_t id) {
  // Position in 0..modulus−1 (GVSP: id − 1).
  const std::uint64_t position = (skips_zero_ ? id - 1 : id) % modulus_;
  FrameCountChange change;
  if (!has_previous_) {
    previous_ = position;
    seen_ = ~std::uint64_t(0);  // what came before the first id was never counted missing
    has_previous_ = true;
    return change;
  }
  const std::uint64_t step = (position + modulus_ - previous_) % modulus_;  // (b − a) mod m, header text
  if (step == 0) {
    ++repeats_;
  } else if (step < modulus_ - step) {  // newer: d < m/2 (m − d > d, without overflow for m = 2^32)
    change.newly_missing = step - 1;
    seen_ = step < kWindow ? (seen_ << step) | 1u : 1u;
    previous_ = position;
  } else {  // older: it came late
    ++late_;
    const std::uint64_t behind = modulus_ - step;
    if (behind < kWindow) {
      const std::uint64_t bit = std::uint64_t(1) << behind;
      if (seen_ & bit) {
        ++repeats_;
      } else {
        seen_ |= bit;
        change.recovered = true;
      }
    }
  }
  return change;
}

}  // namespace tiptrack::devices
