#pragma once
// Rauch–Tung–Striebel smoother over a stored run, for offline reference solutions: the ESKF (eskf.hpp) runs
// forward over the whole run, recording at each IMU epoch k the prior (nominal x⁻_k, covariance P⁻_k, and Φ_k
// from k−1 to k) and the posterior (x⁺_k, P⁺_k after that epoch's updates); the backward pass then runs in
// error-state form about the forward nominal trajectory:
//   C_k   = P⁺_k Φ_{k+1}ᵀ (P⁻_{k+1})⁻¹
//   δx_k  = C_k (x^s_{k+1} ⊖ x⁻_{k+1}),   x^s_k = x⁺_k ⊕ δx_k
//   P^s_k = P⁺_k + C_k (P^s_{k+1} − P⁻_{k+1}) C_kᵀ
// starting from x^s_N = x⁺_N, P^s_N = P⁺_N (⊕, ⊖: eskf_state.hpp). The gain uses a diagonally scaled LDLᵀ
// of P⁻ (its entries span ~12 decades). Offline, the measurements are applied on time: each one right after
// the epoch nearest to it has been propagated, which is what the on-line filter's replay reproduces.
// This is an offline tool: it allocates per epoch (≈ 2 n² doubles).
#include "tiptrack/fusion/eskf.hpp"

#include <vector>

namespace tiptrack::fusion {

struct StoredRun {
  TipInitialState initial;
  std::vector<ImuIncrement> increments;  ///< epoch k = 1..N ends at increments[k−1].t_ns
  std::vector<TipPositionMeasurement> tip_positions;        ///< any order
  std::vector<ShaftDirectionMeasurement> shaft_directions;  ///< any order
};

struct SmoothedRun {
  std::vector<std::int64_t> t_ns;        ///< epochs 0..N
  std::vector<TipEstimate> filtered;     ///< the forward filter after each epoch's updates
  std::vector<TipEstimate> smoothed;
  std::vector<EskfNominal> filtered_nominal;
  std::vector<EskfNominal> smoothed_nominal;
  std::vector<UpdateOutcome> tip_outcomes;    ///< per StoredRun::tip_positions entry, in its order
  std::vector<UpdateOutcome> shaft_outcomes;
  std::vector<double> tip_nis;                ///< NaN where the filter did not evaluate one
};

/// Forward ESKF and backward RTS pass. Throws std::invalid_argument for an empty run.
SmoothedRun smooth_stored_run(const EskfOptions& options, const StoredRun& run);

}  // namespace tiptrack::fusion
