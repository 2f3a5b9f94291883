#pragma once
// Integrity monitor (thesis §1.3, "an audible or visual indication" when the tool can no longer meet its
// accuracy): raises an alarm when the filter's own 3σ bound on the tip position exceeds 1 mm or its 3σ bound
// on the attitude exceeds 1°, and clears it when vision has re-anchored the estimate.
//
// Bounds (norm_quantile_bound, the default): the radius ρ that holds bound_probability (0.9973, the 1-D 3σ
// probability) of the 3-D error's distribution N(0, P): P(‖e‖ ≤ ρ) = 0.9973. ‖e‖² = Σ λ_i z_i² is a weighted
// sum of χ²₁ (λ_i the eigenvalues of P), whose quantile is taken by Pearson's three-moment approximation: with
// the cumulant sums c_j = Σ λ_i^j, (‖e‖² − c₁)/√(2c₂) ≈ (χ²_ν − ν)/√(2ν), ν = c₂³/c₃² ∈ [1, 3], so
//   ρ² = c₁ + √(2c₂)·(χ²_ν(p) − ν)/√(2ν).
// It is exact at both ends — one dominant eigenvalue (ν = 1: ρ = 3σ_max) and an isotropic P (ν = 3:
// ρ = 3.7625σ) — and within Monte Carlo error between (test_integrity_hysteresis.cpp). The tip covariance of
// the ESKF at a camera rate is far from isotropic (the depth of the triangulation, the lever arm's attitude
// term), so the worst-case k·√λ_max with k = 3.7625 (below) overstated the 99.73 % radius by up to 25 % and
// held the bound near 1 mm at 20 fps: most of the alarm's blinks. χ²_ν(p) is tabulated at construction.
// With norm_quantile_bound = false: k·√λ_max of the 3×3 tip-position covariance and of the attitude
// covariance (k = sigma_multiplier), the bound for any covariance shape.
// "3σ" is read as the 3σ probability, 99.73 %, for the quantity the specification limits: the norm of the 3-D
// tip error (and of the 3-D attitude error). The norm exceeds k·σ_max with at most the χ²₃ tail
// P(χ²₃ > k²) (equality for an isotropic covariance), so k = √χ²₃(0.9973) = 3.763 (kThreeSigmaNorm). The
// per-axis k = 3 lets the norm out 2.9 % of the time: in the simulated trial (20 seeds × 20 s, hand-3d, 16
// fps) it missed 2 samples over 1 mm in each occlusion scenario where k = 3.76 missed none in one and one in
// the other (docs/fusion-eskf.md). A covariance that is not finite counts as exceeding.
// Raise: at once, when a bound exceeds its limit or the filter reports itself inconsistent with its fixes
// (TipEstimate::consistency_alarm: the ESKF's NIS window or gated run, consistency_monitor.hpp).
// Clear: only when both bounds have stayed at or below clear_fraction × limit, with no consistency alarm, for
// clear_dwell_s without a break (on the estimates' own time stamps), AND anchor_fixes vision measurements
// have been accepted since the alarm was raised ("clears when vision re-anchors").
//
// Why a dwell. A person reads the alarm as a state ("integrity not guaranteed"), not as a signal to count:
// an alarm that blinks for 10–30 ms each time a fix is late or dropped is unreadable, and its blinks say
// nothing the state does not. The bound itself crosses the limit repeatedly when it hovers near it (after an
// occlusion, while the velocity and attitude covariances still carry the coast, it rises between fixes and
// falls at each fix); the dwell makes those crossings one episode. Raising stays immediate, so the dwell
// never delays an alarm: it only holds one up, which costs availability, not integrity.
//
// The steady state. Where the bound cannot hold between fixes (a low camera rate: at 5 fps the 3σ bound
// exceeds 1 mm in every 0.2 s gap) any dwell longer than the gap already keeps the alarm up throughout. In
// between, where it crosses in most gaps but not all, the alarm would still toggle now and then; so when it
// is raised steady_raises times within steady_window_s the monitor enters the steady state, in which it
// clears only after steady_clear_dwell_s of bounds below the clearing threshold. IntegrityStatus::steady
// tells the two apart (a station shows "integrity not guaranteed" rather than an alarm).
// A re-zero in the reference holder resets the filter (TipFilter::reset) and the monitor (reset()): the
// alarm state then follows the fresh covariance.
#include "tiptrack/fusion/tip_filter.hpp"

#include <array>
#include <cmath>
#include <cstdint>

namespace tiptrack::fusion {

/// √χ²₃(0.9973): the radius, in σ of an isotropic 3-D Gaussian, holding 99.73 % (the 1-D 3σ probability).
inline constexpr double kThreeSigmaNorm = 3.7625;

/// At most this many raise times are remembered for the steady state.
inline constexpr int kMaxSteadyRaises = 16;

struct IntegrityOptions {
  double tip_limit_m = 1e-3;
  double attitude_limit_rad = M_PI / 180.0;
  double sigma_multiplier = kThreeSigmaNorm;
  /// The radius holding this probability of the 3-D error (see top); false: k·√λ_max with sigma_multiplier.
  bool norm_quantile_bound = true;
  double bound_probability = 0.9973;
  /// ≤ 1; below 1 adds hysteresis: once raised, the alarm holds until the bounds are below this share of
  /// the limits. 0.9: right after an outage the first fixes collapse the position covariance while velocity
  /// and attitude still carry the coast, linearised about an estimate that is millimetres off, so the bound
  /// understates the error for a fix or two (hand-3d seed 9 after a 1 s blackout: 0.98 mm true error under a
  /// 0.91 mm bound). With 0.9 the 20-seed occlusion runs miss no sample; the alarm's share of normal running
  /// goes from 3.4 % to 3.5 % (docs/fusion-eskf.md).
  double clear_fraction = 0.9;
  /// Vision measurements accepted since the alarm was raised before it may clear (≥ 1). More than one also
  /// covers the post-outage case above, but costs more availability: with 2, the alarm's share of normal
  /// running doubles (6.4 %), because a bound that hovers near the limit then waits for further fixes.
  int anchor_fixes = 1;
  /// s; ≥ 0. The bounds must stay below the clearing threshold this long before the alarm clears (see top).
  double clear_dwell_s = 1.0;
  /// Raises (1..kMaxSteadyRaises; 0 = no steady state) within steady_window_s that make the alarm steady, and
  /// the dwell that then applies.
  int steady_raises = 3;
  double steady_window_s = 10.0;
  double steady_clear_dwell_s = 5.0;
};

struct IntegrityStatus {
  bool alarm = false;
  bool raised = false;   ///< raised at this call
  bool cleared = false;  ///< cleared at this call
  bool steady = false;   ///< the alarm is in its steady state ("integrity not guaranteed", see top)
  bool consistency = false;  ///< the filter reported itself inconsistent at this call
  double tip_bound_m = 0.0;
  double attitude_bound_rad = 0.0;
};

class IntegrityMonitor {
 public:
  /// Throws std::invalid_argument for non-positive limits or multiplier, clear_fraction outside (0, 1], a
  /// negative dwell or window, or steady_raises outside 0..kMaxSteadyRaises.
  explicit IntegrityMonitor(const IntegrityOptions& options = {});

  /// Evaluate one estimate; vision_accepted: a vision measurement was accepted since the previous call.
  IntegrityStatus update(const TipEstimate& estimate, bool vision_accepted);
  void reset();
  bool alarm() const { return alarm_; }
  bool steady() const { return steady_; }
  const IntegrityOptions& options() const { return options_; }

  /// k·√λ_max of a 3×3 covariance (+∞ if it has a non-finite entry).
  static double bound(const Mat3& covariance, double sigma_multiplier);
  /// The monitor's bound of a 3×3 covariance with its options (norm quantile or k·√λ_max; +∞ if not finite).
  double bound_of(const Mat3& covariance) const;

 private:
  static constexpr int kNuSteps = 200;  // χ²_ν(p) tabulated for ν = 1 + 2i/kNuSteps
  IntegrityOptions options_;
  std::array<double, kNuSteps + 1> chi_square_by_nu_{};
  bool alarm_ = false;
  bool steady_ = false;
  int anchors_since_alarm_ = 0;
  bool below_ = false;             // the bounds are below the clearing threshold since below_since_ns_
  std::int64_t below_since_ns_ = 0;
  std::array<std::int64_t, kMaxSteadyRaises> raise_t_ns_{};  // ring of the latest raise times
  int raises_ = 0;                 // raises remembered (≤ steady_raises)
  int next_raise_ = 0;
};

}  // namespace tiptrack::fusion
