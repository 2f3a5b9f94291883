#pragma once
// Strapdown inertial mechanization in a local-level NED frame fixed to the workspace, driven by the IMU's
// Δθ/Δv increments (thesis §2.2.5–2.2.7). One Strapdown propagates the state of the IMU point A; the tool tip
// is handled by TipNavigator (tip_navigator.hpp).
//
// Per interval k = (t_{k−1}, t_k], h = dt_k, with C_{k−1} = C_b^n(q_{k−1}):
//
//  Attitude (thesis eq. 2.46–2.48). The rotation vector of the body over the interval obeys the Bortz
//  equation σ̇ = ω + ½σ×ω + (1/12)σ×(σ×ω) (eq. 2.48). Its two-sample solution, with the previous interval
//  supplying the curvature of ω (exact for ω linear in time), is the coning correction
//      φ_k = Δθ_k + (1/12) Δθ_{k−1} × Δθ_k,
//  and the update is q_k = q_{k−1} ⊗ exp(φ_k) — eq. 2.46 with exp(Σ/2) written as a quaternion product.
//
//  Velocity (rotation and sculling compensation, Savage 1998 two-sample form):
//      Δv_sf = Δv_k + ½ Δθ_k × Δv_k + (1/6) Δθ_k × (Δθ_k × Δv_k) + (1/12)(Δθ_{k−1} × Δv_k + Δv_{k−1} × Δθ_k)
//      v_k   = v_{k−1} + C_{k−1} Δv_sf + (g_n − 2 ω_ie × v_{k−1}) h          (Coriolis only with Earth rate)
//  Δv_sf is ∫(I + [α(τ)×]) f dτ over the interval (α = ∫ω, the body rotation since t_{k−1}) evaluated for ω
//  and f linear in time across the two intervals: the ½ term is the rotation of the velocity increment, the
//  1/12 term the sculling correction. The (1/6) Δθ×(Δθ×Δv) term is the next order of the rotation,
//  ∫½[α×]² f dτ: without it a tool merely spinning in gravity (ḟ_b = −ω × f_b) accumulates a velocity
//  error of −(h³/6) ω×(ω×f) per step — measured 0.29 m after 60 s at 1 rad/s, 100 Hz (test_strapdown).
//
//  Multi-sample form (StrapdownOptions::samples = n + 1, the current and n previous intervals, 2…6):
//      φ_k   = Δθ_k + Σ_{i=1..n} c_i Δθ_{k−i} × Δθ_k
//      Δv_sf = Δv_k + ½ Δθ_k × Δv_k + (1/6) Δθ_k × (Δθ_k × Δv_k) + Σ_{i=1..n} s_i (Δθ_{k−i} × Δv_k + Δv_{k−i} × Δθ_k)
//  n = 1, c₁ = s₁ = 1/12, is the thesis' two-sample form above. The coefficients come from two kinds of
//  condition, both derived with the intervals' increments written out:
//   - polynomial motion: for ω = a + bτ + cτ² the exact ½∫α×ω over the interval is (h³/12) a×b + (h⁴/12) a×c
//     + …, while Δθ_{k−i} × Δθ_k = i h³ a×b + (i − i²) h⁴ a×c + …, hence Σ i k_i = 1/12 (linear ω; every
//     set here meets it) and Σ i² k_i = 0 (quadratic ω);
//   - pure coning at λ = Ω h (half-angle α): Δθ_{k−i} × Δθ_k has the axial component 4 sin²(λ/2) sin(iλ)
//     sin²α, the true coning per interval is ½ (λ − sin λ) sin²α, so Σ k_i sin(iλ) = g(λ) =
//     (λ − sin λ)/(4(1 − cos λ)) = λ/12 + λ³/360 + λ⁵/10080 + λ⁷/302400 + λ⁹/9580032 + …, matched term
//     by term (Σ k_i (−1)^j i^{2j+1}/(2j+1)! = g_{2j+1}).
//  The coning coefficients c_i take the polynomial conditions first (hand motion: large, slow rotations,
//  where the missing a×c term left a 3e-6 rad tilt after 10 s at 100 Hz, ~0.4 mm of tip error through
//  gravity), then coning terms: n = 5 gives 787/2520, −293/1260, 97/840, −41/1260, 1/252. The sculling
//  coefficients s_i are the pure coning/sculling Taylor match (equivalence of Ignagni 1998), because the
//  rectification that matters there is tremor: 0.1° of attitude tremor at up to 17 Hz about the tip
//  makes the IMU point scull at λ up to 1.07 (100 Hz), where the two-sample form misses 21 % of the
//  rectified acceleration and n = 5 (4247/27720, −703/13860, 61/4620, −31/13860, 1/5544) 0.06 %. Tables in
//  strapdown.cpp; the figures that chose them are in docs/benchmarks.md. Without enough history (first
//  samples, not primed) the order drops to what is available.
//
//  Position, two options (PositionIntegration):
//   - kTrapezoid:  p_k = p_{k−1} + ½ (v_{k−1} + v_k) h.
//   - kIncrementSplit (default): the exact double integral ΔR = v_{k−1} h + C_{k−1} ΔR_sf + ½ g_n h², with
//     ΔR_sf = ∫∫(I + [α×]) f evaluated for the same linear ω, f. Writing A = (Δθ_k + Δθ_{k−1})/2,
//     B = Δθ_k − Δθ_{k−1}, V = (Δv_k + Δv_{k−1})/2, D = Δv_k − Δv_{k−1} (so ω = A/h + B τ/h², f = V/h +
//     D τ/h², τ ∈ [−h, h] measured from t_{k−1}):
//         ΔR_sf = h [ V/2 + D/6 + A×V/6 + A×D/12 + B×V/24 + B×D/40 + Δθ_k×(Δθ_k×Δv_k)/24 ]
//     (the last term the double integral of the second-order rotation above).
//     (The same expansion gives back Δv_sf above: V + D/2 + A×V/2 + A×D/3 + B×V/6 + B×D/8.) This is the
//     position counterpart of the sculling term (Savage's "scrolling" compensation) and removes the
//     trapezoid's h²·Δa/12 error; the choice of default was measured (docs/benchmarks.md).
//  The coning/rotation/sculling terms are switchable (StrapdownOptions) so that tests can compare.
//
//  Earth rate (thesis §2.2.7): off by default, the thesis neglects it. With it on, the gyros' Δθ_ib is
//  reduced to Δθ_nb = Δθ_ib − C_{k−1}ᵀ ω_ie^n h, ω_ie^n = Ω [cos L, 0, −sin L] (NED, latitude L), and the
//  Coriolis term above is added. Transport rate is zero (the frame is fixed to the Earth); g_n is taken as
//  given (it already contains the centripetal term of the local plumb line).
//
// The two-sample terms need the previous increment. At the start it is zero unless prime() supplies it
// (a simulator knows it; a tool resting in its holder has Δθ ≈ 0 anyway). No allocation per sample.
#include "tiptrack/common/types.hpp"
#include "tiptrack/nav/prefilter.hpp"

#include <algorithm>
#include <optional>

namespace tiptrack::nav {

/// Navigation state of the IMU point A: position and velocity in NED, attitude q_nb (body → NED).
struct NavState {
  std::int64_t t_ns = 0;
  Vec3 position = Vec3::Zero();
  Vec3 velocity = Vec3::Zero();
  Quat q_nb = Quat::Identity();
};

enum class PositionIntegration { kTrapezoid, kIncrementSplit };

/// The most previous intervals the coning/sculling terms can use (StrapdownOptions::samples − 1).
inline constexpr int kMaxPreviousIntervals = 5;

struct StrapdownOptions {
  bool coning_compensation = true;    ///< (1/12) Δθ_{k−1} × Δθ_k in the rotation vector
  bool rotation_compensation = true;  ///< ½ Δθ_k × Δv_k in the velocity increment
  bool sculling_compensation = true;  ///< (1/12)(Δθ_{k−1} × Δv_k + Δv_{k−1} × Δθ_k)
  PositionIntegration position_integration = PositionIntegration::kIncrementSplit;
  /// Increments used by the coning/sculling terms: 2 = the thesis' two-sample form, up to 6 (header).
  int samples = 6;
  bool earth_rate = false;            ///< thesis §2.2.7: neglected by default
  double latitude_rad = 0.0;          ///< used only with earth_rate
  Vec3 gravity_n = Vec3(0.0, 0.0, kStandardGravity);
  /// Thesis §2.2.8 band-pass on rates/forces before the mechanization. When enabled, g_n is NOT added
  /// (the high-pass has removed the gravity reaction from the accelerometers); see prefilter.hpp.
  PrefilterOptions prefilter;
};

/// What one update used, for consumers that build on the mechanization (tip navigator, filters).
struct StrapdownStep {
  double dt = 0.0;
  double previous_dt = 0.0;                  ///< 0 when there was no previous interval (not primed)
  Vec3 delta_theta = Vec3::Zero();           ///< Δθ_nb of this interval (after prefilter / Earth rate)
  Vec3 previous_delta_theta = Vec3::Zero();  ///< Δθ_nb of the interval before
  Vec3 delta_velocity = Vec3::Zero();        ///< Δv of this interval (after prefilter)
  Vec3 previous_delta_velocity = Vec3::Zero();
  Mat3 c_previous = Mat3::Identity();        ///< C_b^n at t_{k−1}
  Mat3 c_current = Mat3::Identity();         ///< C_b^n at t_k
};

class Strapdown {
 public:
  explicit Strapdown(const NavState& initial = {}, const StrapdownOptions& options = {});

  /// Supply an increment from before the first update (for the multi-sample terms). Call in time order,
  /// oldest first: prime(k = −3), …, prime(k = 0); up to samples − 1 of them are used.
  void prime(const ImuIncrement& previous);

  /// Propagate over one increment; returns the new state. Throws std::invalid_argument if dt ≤ 0.
  const NavState& update(const ImuIncrement& increment);

  /// Restart from a state (forgets the increment history and the prefilter state).
  void reset(const NavState& state);

  const NavState& state() const { return state_; }
  const StrapdownStep& last_step() const { return step_; }
  const StrapdownOptions& options() const { return options_; }

  /// ω_ie in NED for the configured latitude (zero when Earth rate is off).
  const Vec3& earth_rate_n() const { return earth_rate_n_; }

 private:
  void push_history(const Vec3& delta_theta, const Vec3& delta_velocity);
  void conditioned(const ImuIncrement& increment, const Mat3& c_previous, Vec3& delta_theta,
                   Vec3& delta_velocity);

  StrapdownOptions options_;
  NavState state_;
  StrapdownStep step_;
  double previous_dt_ = 0.0;  // 0 until there is a previous interval
  // History of conditioned increments, [0] = k−1, [1] = k−2, …; history_count_ of them valid.
  Vec3 history_theta_[kMaxPreviousIntervals];
  Vec3 history_velocity_[kMaxPreviousIntervals];
  int history_count_ = 0;
  Vec3 earth_rate_n_ = Vec3::Zero();
  std::optional<BandPassPrefilter> prefilter_;  // built at the first increment, from its rate
};

}  // namespace tiptrack::nav
