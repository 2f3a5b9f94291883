#pragma once
// A short history of a filter's own predictions, to refer a measurement to its time stamp (the thesis
// assumes synchronous data; the camera frame lies between IMU epochs and the chords of eq. 4.4/4.24 hold
// half a frame back). Entries are (t, x) with x = [position-like; velocity-like] (ThesisEkf: [r; v],
// ModifiedEkf: [Δr; Δv]); value_at() interpolates linearly between entries.
//
// When an update corrects the current state by (δp, δv) at time t_k, the stored predictions are corrected
// consistently with the measurement model's H = [I, −δ I; 0, I] (the velocity-like error constant over the
// lag, the position-like one its integral): p_i += δp − (t_k − t_i) δv, v_i += δv. Later measurements with
// an older time stamp then see the corrected past, not the stale prediction. Fixed capacity, no allocation.
#include "tiptrack/common/types.hpp"

#include <array>
#include <cstdint>

namespace tiptrack::fusion {

class PredictionHistory {
 public:
  static constexpr int kCapacity = 128;  ///< 1.28 s at 100 Hz
  using Entry = Eigen::Matrix<double, 6, 1>;

  void clear() { count_ = 0; }

  /// Append (t_ns must not decrease; an entry at the same time replaces the newest).
  void push(std::int64_t t_ns, const Entry& value) {
    if (count_ > 0 && t_ns <= time_[index(count_ - 1)]) {
      value_[index(count_ - 1)] = value;
      time_[index(count_ - 1)] = t_ns;
      return;
    }
    if (count_ == kCapacity) {
      start_ = (start_ + 1) % kCapacity;
      --count_;
    }
    time_[index(count_)] = t_ns;
    value_[index(count_)] = value;
    ++count_;
  }

  /// Linear interpolation at t_ns; false if t_ns lies outside the stored span.
  bool value_at(std::int64_t t_ns, Entry& out) const {
    if (count_ == 0 || t_ns < time_[index(0)] || t_ns > time_[index(count_ - 1)]) return false;
    int hi = count_ - 1;
    while (hi > 0 && time_[index(hi - 1)] >= t_ns) --hi;
    if (hi == 0 || time_[index(hi)] == t_ns) {
      out = value_[index(hi)];
      return true;
    }
    const std::int64_t t0 = time_[index(hi - 1)], t1 = time_[index(hi)];
    const double w = static_cast<double>(t_ns - t0) / static_cast<double>(t1 - t0);
    out = (1.0 - w) * value_[index(hi - 1)] + w * value_[index(hi)];
    return true;
  }

  /// Apply a correction (δp, δv) made at t_ns to every stored prediction (header).
  void correct(std::int64_t t_ns, const Vec3& delta_position, const Vec3& delta_velocity) {
    for (int i = 0; i < count_; ++i) {
      Entry& e = value_[index(i)];
      e.head<3>() += delta_position - ns_to_seconds(t_ns - time_[index(i)]) * delta_velocity;
      e.tail<3>() += delta_velocity;
    }
  }

  int size() const { return count_; }

 private:
  int index(int i) const { return (start_ + i) % kCapacity; }
  std::array<std::int64_t, kCapacity> time_{};
  std::array<Entry, kCapacity> value_{};
  int start_ = 0;
  int count_ = 0;
};

}  // namespace tiptrack::fusion
