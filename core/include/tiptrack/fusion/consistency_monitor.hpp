#pragma once
// Consistency of a filter with its fixes: is the fused solution still the one the tip fixes describe?
// The ESKF (eskf.hpp) feeds it the normalized innovation squared (NIS) of every tip fix, accepted or gated,
// and re-initializes from vision when it reports an inconsistency.
//
// Two tests, each with a false-alarm probability chosen so that a consistent filter practically never trips:
//
// 1. A window of the last N tip fixes. For a consistent filter the innovations are white and ν_i = yᵢᵀSᵢ⁻¹yᵢ
//    is χ²₃; the sum over N fixes is χ²_{3N}. The window trips when Σ min(ν_i, ν_gate) > χ²_{3N}(1 − α).
//    Each term is clipped at the gate's threshold (21.1 for the default gate of 0.9999): a lone outlier,
//    which the gate already rejects, then adds at most 21.1 and cannot trip the window by itself (the default
//    threshold is χ²₃₀(1 − 10⁻⁶) = 82.0: one outlier and nine χ²₃ of mean 3 sum to ≈ 48, two to ≈ 66; three
//    outliers in ten fixes trip it, and so does a mean NIS above 8.2 — a covariance too small by 2.7× in
//    variance). N = 10: 0.5 s at 20 fps, 2 s at 5 fps; long enough to average the χ²₃'s spread (the mean NIS
//    of 10 fixes has σ = √(6/10) = 0.77 about its mean 3), short enough to trip within a second at 20 fps.
//    α = 1e-6 per test: the windows overlap, so by the union bound a consistent filter trips at most α per fix,
//    i.e. ≤ 0.07 times an hour at 20 fps — one needless re-initialization in 14 hours of running.
// 2. A run of M consecutive gated-out tip fixes. A consistent fix is gated with probability 1 − p_gate = 1e-4,
//    so M = 3 in a row happens with 1e-12 — never. Three gated fixes in a row that agree with each other mean
//    the filter, not vision, is wrong: this is the filter that "gates out every fix and never re-acquires".
//    3 fixes: 0.15 s at 20 fps, 0.6 s at 5 fps, both inside the 1 s in which the alarm must be raised.
//
// The inconsistency is latched until the monitor is reset (the ESKF resets it when it re-initializes); the
// ESKF's consistency alarm (TipEstimate::consistency_alarm) then holds until a full window of fixes after the
// re-initialization has passed test 1 (consistent_since_reset()).
// No allocation: fixed-size ring of at most kMaxConsistencyWindow entries; thresholds tabulated at construction.
#include <array>
#include <cstdint>

namespace tiptrack::fusion {

inline constexpr int kMaxConsistencyWindow = 64;

struct ConsistencyOptions {
  bool enabled = true;               ///< false: never report an inconsistency (the ESKF never re-initializes)
  int window_fixes = 10;             ///< N, 1..kMaxConsistencyWindow
  double window_false_alarm = 1e-6;  ///< α of the window test, per fix
  int gated_run = 3;                 ///< M ≥ 1 consecutive gated tip fixes
};

class ConsistencyMonitor {
 public:
  /// gate_nis: the gate's NIS threshold for 3 dof (+∞ without a gate: then no clipping and no gated runs).
  /// Throws std::invalid_argument for a window outside 1..kMaxConsistencyWindow, α outside (0, 1) or M < 1.
  ConsistencyMonitor(const ConsistencyOptions& options, double gate_nis);

  /// One tip fix: its NIS (3 dof) and whether the gate rejected it. Returns true if the solution is now found
  /// inconsistent (and from then on until reset()). A non-finite NIS counts as gated.
  bool add_tip_fix(double nis, bool gated);
  void reset();

  bool inconsistent() const { return inconsistent_; }
  /// A full window of fixes since reset() and the window test passes.
  bool consistent_since_reset() const { return !inconsistent_ && count_ >= options_.window_fixes; }
  /// Σ of the clipped NIS in the window and its threshold for the current fill.
  double window_sum() const { return sum_; }
  double window_threshold() const { return threshold_[static_cast<std::size_t>(count_ < 1 ? 1 : count_)]; }
  const ConsistencyOptions& options() const { return options_; }

 private:
  ConsistencyOptions options_;
  double gate_nis_;
  std::array<double, kMaxConsistencyWindow + 1> threshold_{};  // χ²_{3n}(1 − α), n = fill
  std::array<double, kMaxConsistencyWindow> window_{};
  int next_ = 0, count_ = 0, gated_in_a_row_ = 0;
  double sum_ = 0.0;
  bool inconsistent_ = false;
};

}  // namespace tiptrack::fusion
