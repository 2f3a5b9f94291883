#include "tiptrack/fusion/consistency_monitor.hpp"

#include "tiptrack/fusion/chi_square.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace tiptrack::fusion {

ConsistencyMonitor::ConsistencyMonitor(const ConsistencyOptions& options, double gate_nis)
    : options_(options), gate_nis_(gate_nis) {
  if (options.window_fixes < 1 || options.window_fixes > kMaxConsistencyWindow) {
    throw std::invalid_argument("ConsistencyOptions: window_fixes must be in 1.." +
                                std::to_string(kMaxConsistencyWindow) + " (got " +
                                std::to_string(options.window_fixes) + ")");
  }
  if (!(options.window_false_alarm > 0.0 && options.window_false_alarm < 1.0)) {
    throw std::invalid_argument("ConsistencyOptions: window_false_alarm must be in (0, 1) (got " +
                                std::to_string(options.window_false_alarm) + ")");
  }
  if (options.gated_run < 1) {
    throw std::invalid_argument("ConsistencyOptions: gated_run must be >= 1 (got " +
                                std::to_string(options.gated_run) + ")");
  }
  threshold_[0] = std::numeric_limits<double>::infinity();
  for (int n = 1; n <= options.window_fixes; ++n) {
    threshold_[static_cast<std::size_t>(n)] = chi_square_quantile(1.0 - options.window_false_alarm, 3.0 * n);
  }
}

bool ConsistencyMonitor::add_tip_fix(double nis, bool gated) {
  if (!options_.enabled) return false;
  const bool rejected = gated || !std::isfinite(nis);
  const double clipped = std::isfinite(nis) ? std::min(nis, gate_nis_) : gate_nis_;
  const double term = std::isfinite(clipped) ? clipped : 0.0;  // no gate and a NaN NIS: no information
  const std::size_t slot = static_cast<std::size_t>(next_);
  if (count_ == options_.window_fixes) sum_ -= window_[slot];
  else ++count_;
  window_[slot] = term;
  sum_ += term;
  next_ = (next_ + 1) % options_.window_fixes;
  gated_in_a_row_ = rejected && std::isfinite(gate_nis_) ? gated_in_a_row_ + 1 : 0;
  if (sum_ > threshold_[static_cast<std::size_t>(count_)] || gated_in_a_row_ >= options_.gated_run) {
    inconsistent_ = true;
  }
  return inconsistent_;
}

void ConsistencyMonitor::reset() {
  window_.fill(0.0);
  next_ = 0;
  count_ = 0;
  gated_in_a_row_ = 0;
  sum_ = 0.0;
  inconsistent_ = false;
}

}  // namespace tiptrack::fusion
