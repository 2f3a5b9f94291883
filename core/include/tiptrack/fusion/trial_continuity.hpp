#pragma once
// Continuity of the integrity alarm in a trial: how often it is up when nothing is wrong, beside how often it
// is down when something is (the missed samples). Computed from a run's per-epoch series (sim_trial.hpp).
//
// Definitions (limit L = the monitor's tip limit, 1 mm by default):
//  - normal running: the epochs at t ≥ settle_s (the start from the holder: the initial covariance's bound is
//    above the limit until the first fixes, then the clearing dwell runs) outside every occlusion window
//    [start, end + recovery_s) (recovery_s: the re-anchoring after vision returns, when an alarm is the
//    expected answer to the coast);
//  - a false-alarm episode: an alarm episode raised during normal running in which the true tip error stays
//    ≤ L throughout (an episode in which it exceeds L is a true alarm); its duration runs to the clearing (or
//    the end of the run);
//  - the alarm's share of normal running: alarm epochs in normal running / epochs of normal running;
//  - state changes: raises and clears during normal running; the shortest interval between two consecutive
//    ones and the largest number within any 1 s (at a low camera rate the alarm must change state at most
//    once a second);
//  - missed samples: epochs with a true error > L and no alarm, over the whole run (the integrity figure).
#include "tiptrack/fusion/sim_trial_options.hpp"

#include <cstdint>
#include <limits>
#include <vector>

namespace tiptrack::trial {

struct ContinuityOptions {
  double limit_m = 1e-3;
  double settle_s = 2.0;
  double recovery_s = 1.0;
};

struct TrialContinuity {
  double normal_running_s = 0.0;
  int false_episodes = 0;
  double false_episodes_per_minute = 0.0;
  double shortest_false_episode_s = std::numeric_limits<double>::quiet_NaN();
  double longest_false_episode_s = std::numeric_limits<double>::quiet_NaN();
  double false_alarm_s = 0.0;              ///< total duration of the false-alarm episodes (inside normal running)
  double alarm_share = 0.0;                ///< of normal running
  int state_changes = 0;                   ///< in normal running
  double shortest_state_interval_s = std::numeric_limits<double>::infinity();
  int max_state_changes_per_second = 0;
  std::int64_t missed_samples = 0;
  std::vector<double> false_episode_durations_s;
};

/// From the series of one run. t_s, tip_error_m and alarm as in TrialSeries; occlusions as the trial's.
TrialContinuity trial_continuity(const std::vector<double>& t_s, const std::vector<double>& tip_error_m,
                                 const std::vector<unsigned char>& alarm,
                                 const std::vector<CameraOcclusion>& occlusions, const ContinuityOptions& options = {});

}  // namespace tiptrack::trial
