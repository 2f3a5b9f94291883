// RTS smoother over a stored run; see rts_smoother.hpp.
#include "tiptrack/fusion/rts_smoother.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <limits>
#include <numeric>
#include <stdexcept>

namespace tiptrack::fusion {

namespace {

using Dense = Eigen::MatrixXd;

struct EpochRecord {
  EskfNominal prior_nominal, posterior_nominal;
  Dense prior, posterior, transition;  // posterior empty: same as prior
};

Dense active(const EskfMatrix& m, int n) { return m.topLeftCorner(n, n); }

TipEstimate estimate_from(const EskfNominal& nominal, const Dense& p, const EskfLayout& layout) {
  TipEstimate e;
  const int n = layout.dimension;
  e.t_ns = nominal.imu.t_ns;
  e.tip_position_n = nominal.tip_position();
  e.tip_velocity_n = nominal.tip_velocity();
  e.q_nb = nominal.imu.q_nb;
  const Eigen::MatrixXd j = tip_position_jacobian(nominal, layout).leftCols(n);
  e.tip_position_covariance = j * p * j.transpose();
  e.attitude_covariance = p.block<3, 3>(eskf_index::kAttitude, eskf_index::kAttitude);
  e.valid = true;
  return e;
}

/// C = P⁺ Φᵀ (P⁻)⁻¹ with P⁻ scaled to unit diagonal before the factorisation.
Dense smoother_gain(const Dense& posterior, const Dense& transition, const Dense& prior) {
  const Eigen::Index n = prior.rows();
  Eigen::VectorXd d(n);
  for (Eigen::Index i = 0; i < n; ++i) d[i] = prior(i, i) > 0.0 ? 1.0 / std::sqrt(prior(i, i)) : 1.0;
  const Dense scaled = d.asDiagonal() * prior * d.asDiagonal();
  const Eigen::LDLT<Dense> ldlt(scaled);
  // Cᵀ = (P⁻)⁻¹ Φ P⁺ = D (D P⁻ D)⁻¹ D Φ P⁺.
  const Dense rhs = d.asDiagonal() * (transition * posterior);
  return (d.asDiagonal() * ldlt.solve(rhs)).transpose();
}

}  // namespace

SmoothedRun smooth_stored_run(const EskfOptions& options, const StoredRun& run) {
  if (run.increments.empty()) throw std::invalid_argument("smooth_stored_run: the run has no increments");
  Eskf filter(options);
  filter.reset(run.initial);
  const EskfLayout layout = filter.layout();
  const int n = layout.dimension;
  const std::size_t epochs = run.increments.size() + 1;

  // Measurements in time order (tips before shafts at equal times).
  struct Pending {
    std::int64_t t_ns;
    bool shaft;
    std::size_t index;
  };
  std::vector<Pending> pending;
  pending.reserve(run.tip_positions.size() + run.shaft_directions.size());
  for (std::size_t i = 0; i < run.tip_positions.size(); ++i) pending.push_back({run.tip_positions[i].t_ns, false, i});
  for (std::size_t i = 0; i < run.shaft_directions.size(); ++i) pending.push_back({run.shaft_directions[i].t_ns, true, i});
  std::stable_sort(pending.begin(), pending.end(), [](const Pending& a, const Pending& b) {
    return a.t_ns != b.t_ns ? a.t_ns < b.t_ns : (!a.shaft && b.shaft);
  });

  SmoothedRun out;
  out.tip_outcomes.assign(run.tip_positions.size(), UpdateOutcome::kIgnored);
  out.shaft_outcomes.assign(run.shaft_directions.size(), UpdateOutcome::kIgnored);
  out.tip_nis.assign(run.tip_positions.size(), std::numeric_limits<double>::quiet_NaN());
  std::vector<EpochRecord> records(epochs);
  std::size_t next = 0;

  auto apply_due = [&](std::size_t epoch) {
    // Due: nearest epoch is this one, i.e. t' ≤ midpoint to the next epoch (or the last epoch).
    const bool last = epoch + 1 == epochs;
    const double now = ns_to_seconds(filter.nominal().imu.t_ns);
    const double midpoint = last ? std::numeric_limits<double>::infinity()
                                 : 0.5 * (now + ns_to_seconds(run.increments[epoch].t_ns));
    bool updated = false;
    while (next < pending.size() &&
           ns_to_seconds(pending[next].t_ns) + filter.nominal().time_offset_s <= midpoint) {
      const Pending& p = pending[next++];
      if (p.shaft) {
        out.shaft_outcomes[p.index] = filter.update_shaft_direction(run.shaft_directions[p.index]);
        updated = updated || out.shaft_outcomes[p.index] == UpdateOutcome::kAccepted;
      } else {
        out.tip_outcomes[p.index] = filter.update_tip_position(run.tip_positions[p.index]);
        out.tip_nis[p.index] = filter.last_nis();
        updated = updated || out.tip_outcomes[p.index] == UpdateOutcome::kAccepted;
      }
    }
    return updated;
  };

  records[0].prior_nominal = filter.nominal();
  records[0].prior = active(filter.covariance(), n);
  records[0].transition = Dense::Identity(n, n);
  for (std::size_t k = 0; k < epochs; ++k) {
    if (k > 0) {
      filter.propagate(run.increments[k - 1]);
      records[k].prior_nominal = filter.nominal();
      records[k].prior = active(filter.covariance(), n);
      records[k].transition = filter.last_transition().topLeftCorner(n, n);
    }
    if (apply_due(k)) records[k].posterior = active(filter.covariance(), n);
    records[k].posterior_nominal = filter.nominal();
    out.t_ns.push_back(filter.nominal().imu.t_ns);
  }

  // Backward pass.
  out.filtered.resize(epochs);
  out.smoothed.resize(epochs);
  out.filtered_nominal.resize(epochs);
  out.smoothed_nominal.resize(epochs);
  auto posterior_of = [&](std::size_t k) -> const Dense& {
    return records[k].posterior.size() ? records[k].posterior : records[k].prior;
  };
  Dense smoothed_p = posterior_of(epochs - 1);
  EskfNominal smoothed_x = records[epochs - 1].posterior_nominal;
  out.smoothed_nominal[epochs - 1] = smoothed_x;
  out.smoothed[epochs - 1] = estimate_from(smoothed_x, smoothed_p, layout);
  for (std::size_t k = epochs - 1; k-- > 0;) {
    const Dense& p_post = posterior_of(k);
    const EpochRecord& ahead = records[k + 1];
    const Dense gain = smoother_gain(p_post, ahead.transition, ahead.prior);
    const EskfVector difference = error_between(smoothed_x, ahead.prior_nominal, layout);
    EskfVector correction = EskfVector::Zero();
    correction.head(n) = gain * difference.head(n);
    EskfNominal x = records[k].posterior_nominal;
    inject_error(x, correction, layout);
    x.omega_b -= correction.segment<3>(eskf_index::kGyroBias);
    smoothed_p = p_post + gain * (smoothed_p - ahead.prior) * gain.transpose();
    smoothed_p = 0.5 * (smoothed_p + smoothed_p.transpose()).eval();
    smoothed_x = x;
    out.smoothed_nominal[k] = x;
    out.smoothed[k] = estimate_from(x, smoothed_p, layout);
  }
  for (std::size_t k = 0; k < epochs; ++k) {
    out.filtered_nominal[k] = records[k].posterior_nominal;
    out.filtered[k] = estimate_from(records[k].posterior_nominal, posterior_of(k), layout);
  }
  return out;
}

}  // namespace tiptrack::fusion
