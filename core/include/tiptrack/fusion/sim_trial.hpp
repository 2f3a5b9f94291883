#pragma once
// The simulated trial: one filter over a TrialInputs (trial_inputs.hpp), with the integrity monitor, and its
// figures against the truth (trial_metrics.hpp). run_sim_trial() makes the inputs and runs options.filter.
//
// The filter loop, per IMU epoch k = 1..N: propagate(increment k), then every fix (and shaft direction) whose
// delivery epoch is k, in time order; then estimate(), the monitor and the error accumulators. Per-epoch
// series are preallocated: no allocation per sample (the filters allocate nothing either, eskf.hpp).
// Filters are made by fusion::TipFilterFactory from settings_for(inputs): the IMU's noise densities and spec
// (the ESKF bounds the GM bank, eskf_options.hpp), the lever arm, the ranges.
#include "tiptrack/fusion/filter_factory.hpp"
#include "tiptrack/fusion/integrity_monitor.hpp"
#include "tiptrack/fusion/trial_inputs.hpp"
#include "tiptrack/fusion/trial_metrics.hpp"

#include <limits>
#include <string>
#include <vector>

namespace tiptrack::trial {

/// Per-epoch series of a run (epochs 1..N at index k − 1).
struct TrialSeries {
  std::vector<double> t_s;
  std::vector<double> tip_error_m;        ///< NaN where the estimate is not valid
  std::vector<double> attitude_error_rad;
  std::vector<double> tip_bound_m;        ///< the monitor's 3σ tip bound (+∞ without a covariance)
  std::vector<unsigned char> alarm;
  std::vector<Vec3> tip_position_n;
};

struct TrialRun {
  std::string filter;
  TrialMetrics metrics;
  TrialSeries series;
};

struct TrialRunOptions {
  bool pcrb = true;               ///< compute the PCRB efficiency (≈ the cost of an ESKF run)
  /// mean_tip_pcrb(inputs) if already known (a benchmark runs several filters on one input); NaN: compute.
  double mean_tip_pcrb_m2 = std::numeric_limits<double>::quiet_NaN();
  bool keep_series = true;
  fusion::IntegrityOptions integrity;
  /// Settle and recovery allowances of the continuity figures (the limit is integrity.tip_limit_m).
  ContinuityOptions continuity;
};

/// Filter settings for the inputs: noise densities and spec of the IMU model, the true lever arm.
fusion::TipFilterSettings settings_for(const TrialInputs& inputs);

/// Runs the named filter (a TipFilterFactory name) on the inputs. Throws std::invalid_argument for an unknown
/// filter.
TrialRun run_trial_filter(const TrialInputs& inputs, const std::string& filter,
                          const TrialRunOptions& run_options = {});
/// As above with explicit settings (e.g. modified noise).
TrialRun run_trial_filter(const TrialInputs& inputs, const std::string& filter,
                          const fusion::TipFilterSettings& settings, const TrialRunOptions& run_options);

/// Mean of the tip PCRB's trace over the epochs 0..N (m²), for the efficiency; computed with the ESKF's model.
double mean_tip_pcrb(const TrialInputs& inputs);

/// make_trial_inputs + run_trial_filter(options.filter).
TrialRun run_sim_trial(const SimTrialOptions& options, const TrialProgress& progress = {},
                       const TrialRunOptions& run_options = {});

}  // namespace tiptrack::trial
