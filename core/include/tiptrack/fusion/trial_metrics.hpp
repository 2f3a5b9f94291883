#pragma once
// Figures of one filter run against the truth (the JSON of `tiptrack sim-trial`):
//  - tip error e_k = |p̂_tip,k − p_tip(t_k)| at every IMU epoch k = 1..N (the output, whatever its age):
//    RMS, 95th percentile (nearest rank) and maximum, mm;
//  - attitude error |rotvec(q_true ⊗ q̂⁻¹)|, RMS in degrees (NaN for vision-only, which has no attitude);
//  - output rate: epochs with a valid estimate whose time stamp advanced, per second of run;
//  - NEES mean: e_kᵀ P_k⁻¹ e_k of the tip position (3 dof) over the epochs with a finite covariance (NaN if
//    none); NIS mean: of the tip-position updates (accepted or gated; 3 dof);
//  - PCRB efficiency: tip RMS / √(mean trace of the tip PCRB) (fusion/pcrb.hpp; the bound of the ESKF's model
//    along the truth, with the fixes vision delivered), NaN if not computed;
//  - alarm episodes of the integrity monitor (fusion/integrity_monitor.hpp, default limits 1 mm / 1°):
//    [start, end) in s with the largest true tip error inside; alarm_missed_samples: epochs with e_k > 1 mm
//    and no alarm;
//  - continuity of the alarm (trial_continuity.hpp): false-alarm episodes in normal running, their durations,
//    the alarm's share of normal running, its state changes.
#include "tiptrack/fusion/trial_continuity.hpp"

#include <cstdint>
#include <limits>
#include <vector>

namespace tiptrack::trial {

struct AlarmEpisode {
  double start_s = 0.0;
  double end_s = 0.0;  ///< the epoch the alarm cleared (or the end of the run)
  double max_true_error_mm = 0.0;
};

struct TrialMetrics {
  double tip_rms_mm = std::numeric_limits<double>::quiet_NaN();
  double tip_p95_mm = std::numeric_limits<double>::quiet_NaN();
  double tip_max_mm = std::numeric_limits<double>::quiet_NaN();
  double attitude_rms_deg = std::numeric_limits<double>::quiet_NaN();
  double output_rate_hz = 0.0;
  double nees_mean = std::numeric_limits<double>::quiet_NaN();
  double nis_mean = std::numeric_limits<double>::quiet_NaN();
  double pcrb_efficiency = std::numeric_limits<double>::quiet_NaN();
  std::vector<AlarmEpisode> alarm_episodes;
  std::int64_t alarm_missed_samples = 0;
  TrialContinuity continuity;
  // Counts behind the figures.
  std::int64_t samples = 0;            ///< epochs with a valid estimate
  std::int64_t alarm_samples = 0;
  std::int64_t fixes_accepted = 0;
  std::int64_t fixes_rejected = 0;     ///< by the filter's gate
  std::int64_t shafts_accepted = 0;
  std::int64_t reinitializations = 0;  ///< the ESKF's re-initializations from vision (0 for the other filters)
};

}  // namespace tiptrack::trial
