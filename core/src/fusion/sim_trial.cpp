#include "tiptrack/fusion/sim_trial.hpp"

#include "tiptrack/common/rotation.hpp"
#include "tiptrack/fusion/eskf.hpp"
#include "tiptrack/fusion/pcrb.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace tiptrack::trial {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double nearest_rank_percentile(std::vector<double> values, double percentile) {
  if (values.empty()) return kNaN;
  const auto rank = static_cast<std::size_t>(std::ceil(percentile / 100.0 * values.size()));
  const std::size_t index = std::min(values.size() - 1, rank > 0 ? rank - 1 : 0);
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(index), values.end());
  return values[index];
}

}  // namespace

fusion::TipFilterSettings settings_for(const TrialInputs& inputs) {
  fusion::TipFilterSettings s;
  s.lever_arm_b = inputs.options.lever_arm_b;
  s.imu_noise = inputs.model->noise_densities();
  s.imu_spec = std::make_shared<const imu::ImuSpec>(inputs.spec);
  s.gyro_range_rad_s = inputs.spec.gyro.range;
  s.accel_range_m_s2 = inputs.spec.accel.range;
  return s;
}

double mean_tip_pcrb(const TrialInputs& inputs) {
  const fusion::EskfOptions options = fusion::eskf_options(settings_for(inputs));
  fusion::PcrbTruth truth;
  truth.increments = inputs.exact;
  truth.imu = inputs.imu_truth;
  const fusion::PcrbResult bound =
      fusion::posterior_cramer_rao_bound(options, inputs.initial, truth, inputs.tips, inputs.shafts,
                                         fusion::PcrbDelivery{inputs.tip_delivery_epoch, inputs.shaft_delivery_epoch});
  double sum = 0.0;
  for (const Mat3& b : bound.tip_position) sum += b.trace();
  return bound.tip_position.empty() ? kNaN : sum / static_cast<double>(bound.tip_position.size());
}

TrialRun run_trial_filter(const TrialInputs& inputs, const std::string& filter, const TrialRunOptions& run_options) {
  return run_trial_filter(inputs, filter, settings_for(inputs), run_options);
}

TrialRun run_trial_filter(const TrialInputs& inputs, const std::string& filter_name,
                          const fusion::TipFilterSettings& settings, const TrialRunOptions& run_options) {
  const fusion::TipFilterFactory factory;
  const std::unique_ptr<fusion::TipFilter> filter = factory.make(filter_name, settings);
  fusion::IntegrityMonitor monitor(run_options.integrity);
  const bool has_attitude = filter_name != "vision-only";

  TrialRun run;
  run.filter = filter_name;
  TrialMetrics& m = run.metrics;
  const std::int64_t n = inputs.epochs();
  const auto size = static_cast<std::size_t>(n);
  TrialSeries& series = run.series;
  series.t_s.assign(size, kNaN);
  series.tip_error_m.assign(size, kNaN);
  series.attitude_error_rad.assign(size, kNaN);
  series.tip_bound_m.assign(size, kNaN);
  series.alarm.assign(size, 0);
  series.tip_position_n.assign(size, Vec3::Constant(kNaN));

  filter->reset(inputs.initial);
  monitor.reset();
  std::size_t next_tip = 0, next_shaft = 0;
  double tip_sum2 = 0.0, attitude_sum2 = 0.0, nees_sum = 0.0, nis_sum = 0.0;
  std::int64_t attitude_count = 0, nees_count = 0, nis_count = 0, outputs = 0;
  std::int64_t last_output_t_ns = std::numeric_limits<std::int64_t>::min();
  bool in_episode = false;
  AlarmEpisode episode;
  const double missed_threshold_m = run_options.integrity.tip_limit_m;

  for (std::int64_t k = 1; k <= n; ++k) {
    filter->propagate(inputs.increments[static_cast<std::size_t>(k - 1)]);
    bool vision_accepted = false;
    while (next_tip < inputs.tips.size() && inputs.tip_delivery_epoch[next_tip] <= k) {
      const fusion::UpdateOutcome outcome = filter->update_tip_position(inputs.tips[next_tip++]);
      if (outcome == fusion::UpdateOutcome::kIgnored) continue;
      if (outcome == fusion::UpdateOutcome::kAccepted) {
        vision_accepted = true;
        ++m.fixes_accepted;
      } else {
        ++m.fixes_rejected;
      }
      const double nis = filter->last_nis();
      if (std::isfinite(nis) && filter->last_nis_dof() == 3) {
        nis_sum += nis;
        ++nis_count;
      }
    }
    while (next_shaft < inputs.shafts.size() && inputs.shaft_delivery_epoch[next_shaft] <= k) {
      if (filter->update_shaft_direction(inputs.shafts[next_shaft++]) == fusion::UpdateOutcome::kAccepted) {
        vision_accepted = true;
        ++m.shafts_accepted;
      }
    }
    const fusion::TipEstimate estimate = filter->estimate();
    const fusion::IntegrityStatus status = monitor.update(estimate, vision_accepted);
    const std::size_t i = static_cast<std::size_t>(k - 1);
    const double t = inputs.epoch_time_s(k);
    series.t_s[i] = t;
    series.alarm[i] = status.alarm ? 1 : 0;
    series.tip_bound_m[i] = status.tip_bound_m;
    if (status.alarm) ++m.alarm_samples;
    double error = kNaN;
    if (estimate.valid && estimate.tip_position_n.allFinite()) {
      const KinematicState& truth_tip = inputs.tip_truth[static_cast<std::size_t>(k)];
      const Vec3 e = estimate.tip_position_n - truth_tip.position;
      error = e.norm();
      ++m.samples;
      tip_sum2 += e.squaredNorm();
      series.tip_error_m[i] = error;
      series.tip_position_n[i] = estimate.tip_position_n;
      if (estimate.t_ns != last_output_t_ns) {
        ++outputs;
        last_output_t_ns = estimate.t_ns;
      }
      if (has_attitude) {
        const double angle =
            rotation_angle_between(estimate.q_nb, inputs.imu_truth[static_cast<std::size_t>(k)].q_nb);
        attitude_sum2 += angle * angle;
        ++attitude_count;
        series.attitude_error_rad[i] = angle;
      }
      if (estimate.tip_position_covariance.allFinite()) {
        const Eigen::LLT<Mat3> llt(estimate.tip_position_covariance);
        if (llt.info() == Eigen::Success) {
          nees_sum += e.dot(llt.solve(e));
          ++nees_count;
        }
      }
    }
    const bool over = !(error <= missed_threshold_m);  // an invalid estimate counts as over the limit
    if (over && !status.alarm) ++m.alarm_missed_samples;
    if (status.alarm && !in_episode) {
      in_episode = true;
      episode = AlarmEpisode{t, t, 0.0};
    }
    if (in_episode) {
      if (std::isfinite(error)) episode.max_true_error_mm = std::max(episode.max_true_error_mm, error * 1e3);
      if (!status.alarm) {
        episode.end_s = t;
        m.alarm_episodes.push_back(episode);
        in_episode = false;
      }
    }
  }
  if (in_episode) {
    episode.end_s = inputs.epoch_time_s(n);
    m.alarm_episodes.push_back(episode);
  }

  const double duration = inputs.epoch_time_s(n) - inputs.epoch_time_s(0);
  m.output_rate_hz = duration > 0.0 ? outputs / duration : 0.0;
  if (m.samples > 0) {
    m.tip_rms_mm = std::sqrt(tip_sum2 / m.samples) * 1e3;
    std::vector<double> valid;
    valid.reserve(size);
    double largest = 0.0;
    for (const double e : series.tip_error_m) {
      if (std::isfinite(e)) {
        valid.push_back(e);
        largest = std::max(largest, e);
      }
    }
    m.tip_p95_mm = nearest_rank_percentile(std::move(valid), 95.0) * 1e3;
    m.tip_max_mm = largest * 1e3;
  }
  if (attitude_count > 0) m.attitude_rms_deg = std::sqrt(attitude_sum2 / attitude_count) * 180.0 / M_PI;
  if (nees_count > 0) m.nees_mean = nees_sum / nees_count;
  if (nis_count > 0) m.nis_mean = nis_sum / nis_count;
  if (run_options.pcrb && m.samples > 0) {
    const double bound = std::isfinite(run_options.mean_tip_pcrb_m2) ? run_options.mean_tip_pcrb_m2 : mean_tip_pcrb(inputs);
    if (bound > 0.0) m.pcrb_efficiency = (m.tip_rms_mm * 1e-3) / std::sqrt(bound);
  }
  ContinuityOptions continuity = run_options.continuity;
  continuity.limit_m = run_options.integrity.tip_limit_m;
  m.continuity = trial_continuity(series.t_s, series.tip_error_m, series.alarm, inputs.options.occlusions, continuity);
  if (const auto* eskf = dynamic_cast<const fusion::Eskf*>(filter.get())) {
    m.reinitializations = eskf->diagnostics().reinitializations;
  }
  if (!run_options.keep_series) run.series = TrialSeries{};
  return run;
}

TrialRun run_sim_trial(const SimTrialOptions& options, const TrialProgress& progress, const TrialRunOptions& run_options) {
  const TrialInputs inputs = make_trial_inputs(options, progress);
  return run_trial_filter(inputs, options.filter, run_options);
}

}  // namespace tiptrack::trial
