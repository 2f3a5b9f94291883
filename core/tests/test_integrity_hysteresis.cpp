// The integrity monitor's hysteresis (integrity_monitor.hpp): raise at once, clear after the dwell, one
// episode for a bound that hovers at the limit, the steady state where the bound cannot hold between fixes.
#include "tiptrack/fusion/integrity_monitor.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace tiptrack::fusion {
namespace {

TipEstimate with_bound(double t_s, double tip_bound_m, bool consistency_alarm = false) {
  TipEstimate e;
  e.valid = true;
  e.t_ns = seconds_to_ns(t_s);
  const double sigma = tip_bound_m / kThreeSigmaNorm;
  e.tip_position_covariance = sigma * sigma * Mat3::Identity();
  e.attitude_covariance = 1e-8 * Mat3::Identity();
  e.consistency_alarm = consistency_alarm;
  return e;
}

struct Episodes {
  int raises = 0, clears = 0;
  bool steady_seen = false;
};

// A bound that crosses the 1 mm limit every 0.3 s (0.95 ↔ 1.05 mm) for 3 s, then stays at 0.5 mm: one raise,
// and the clear comes one dwell after the last crossing.
TEST(IntegrityHysteresis, CrossingsWithinTheDwellAreOneEpisode) {
  IntegrityOptions options;
  options.clear_dwell_s = 1.0;
  options.steady_raises = 0;
  IntegrityMonitor monitor(options);
  Episodes n;
  double cleared_at = -1.0;
  for (int k = 0; k <= 600; ++k) {
    const double t = 0.01 * k;
    const double bound = t < 3.0 ? (std::fmod(t, 0.3) < 0.1 ? 1.05e-3 : 0.5e-3) : 0.5e-3;
    const IntegrityStatus s = monitor.update(with_bound(t, bound), true);
    n.raises += s.raised;
    n.clears += s.cleared;
    if (s.cleared) cleared_at = t;
  }
  EXPECT_EQ(n.raises, 1);
  EXPECT_EQ(n.clears, 1);
  // The last crossing ends at 2.79 s (the bound is below from 2.80 s): the clear is 1 s later.
  EXPECT_NEAR(cleared_at, 2.8 + 1.0, 0.011);
  // Without the dwell the same bound blinks ten times.
  IntegrityOptions blink = options;
  blink.clear_dwell_s = 0.0;
  IntegrityMonitor blinking(blink);
  int raises = 0;
  for (int k = 0; k <= 600; ++k) {
    const double t = 0.01 * k;
    raises += blinking.update(with_bound(t, t < 3.0 ? (std::fmod(t, 0.3) < 0.1 ? 1.05e-3 : 0.5e-3) : 0.5e-3), true).raised;
  }
  EXPECT_EQ(raises, 10);
}

// Raising is immediate, also on the filter's consistency alarm, whatever the bound.
TEST(IntegrityHysteresis, RaisesAtOnce) {
  IntegrityMonitor monitor;
  EXPECT_FALSE(monitor.update(with_bound(0.0, 0.5e-3), true).alarm);
  EXPECT_TRUE(monitor.update(with_bound(0.01, 1.01e-3), false).raised);
  IntegrityMonitor consistency;
  EXPECT_FALSE(consistency.update(with_bound(0.0, 0.5e-3), true).alarm);
  const IntegrityStatus s = consistency.update(with_bound(0.01, 0.5e-3, true), true);
  EXPECT_TRUE(s.raised);
  EXPECT_TRUE(s.consistency);
  // It holds while the consistency alarm does, and then for the dwell.
  for (int k = 2; k < 100; ++k) EXPECT_TRUE(consistency.update(with_bound(0.01 * k, 0.5e-3, true), true).alarm);
  double cleared = -1.0;
  for (int k = 100; k < 400 && cleared < 0.0; ++k) {
    if (consistency.update(with_bound(0.01 * k, 0.5e-3), true).cleared) cleared = 0.01 * k;
  }
  EXPECT_NEAR(cleared, 1.0 + IntegrityOptions{}.clear_dwell_s, 0.011);
}

// 5 fps: the bound passes the limit in every 0.2 s gap (0.6 mm at each fix, 1.2 mm before the next). The alarm
// is raised once and stays up: a steady state for the whole run, not a blink per gap.
TEST(IntegrityHysteresis, LowCameraRateGivesASteadyState) {
  IntegrityMonitor monitor;
  Episodes n;
  int steady_epochs = 0, epochs = 0;
  for (int k = 0; k <= 6000; ++k) {
    const double t = 0.01 * k;
    const double since_fix = std::fmod(t, 0.2);
    const double bound = 0.6e-3 + 3.0e-3 * since_fix;
    const IntegrityStatus s = monitor.update(with_bound(t, bound), std::fmod(t + 1e-9, 0.2) < 0.01);
    n.raises += s.raised;
    n.clears += s.cleared;
    if (t > 1.0) {
      ++epochs;
      steady_epochs += s.alarm;
    }
  }
  EXPECT_EQ(n.raises, 1);
  EXPECT_EQ(n.clears, 0);
  EXPECT_EQ(steady_epochs, epochs);
}

// Where the bound crosses in some gaps and not in others (clearing between), the third raise within the window
// makes the alarm steady: it then waits the longer steady dwell, and the state changes at most once a second.
TEST(IntegrityHysteresis, RepeatedRaisesEnterTheSteadyState) {
  IntegrityOptions options;
  IntegrityMonitor monitor(options);
  int raises = 0, clears = 0;
  double last_change = -10.0, shortest = 1e9;
  bool steady = false;
  for (int k = 0; k <= 6000; ++k) {
    const double t = 0.01 * k;
    // 1.1 mm for 0.05 s every 1.6 s (then 0.5 mm): with the 1 s dwell alone the alarm would toggle each 1.6 s.
    const double bound = std::fmod(t, 1.6) < 0.05 && t < 40.0 ? 1.1e-3 : 0.5e-3;
    const IntegrityStatus s = monitor.update(with_bound(t, bound), true);
    if (s.raised || s.cleared) {
      shortest = std::min(shortest, t - last_change);
      last_change = t;
    }
    raises += s.raised;
    clears += s.cleared;
    steady = steady || s.steady;
  }
  EXPECT_TRUE(steady);
  EXPECT_EQ(raises, options.steady_raises);  // steady from the third raise until the crossings stop at 40 s
  EXPECT_EQ(clears, options.steady_raises);
  EXPECT_GE(shortest, 0.5);
  IntegrityOptions negative_dwell;
  negative_dwell.clear_dwell_s = -1.0;
  EXPECT_THROW(IntegrityMonitor{negative_dwell}, std::invalid_argument);
}

}  // namespace
}  // namespace tiptrack::fusion
