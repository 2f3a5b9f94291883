#pragma once
// The thesis' "general" EKF (Parnian 2008, §4.1) in its two modes of §4.3, "continuous" and "switch".
//
// What r is. The state is the TOOL TIP, not the IMU: X = [r, v, q] with r, v the tip position and velocity
// in NED (thesis eq. 2.50: "r^n and v^n denote the position and velocity of the tool tip"), q = q_nb. The
// lever arm enters only through the tip acceleration of eq. 2.23, a_P = C (f − a_t − a_n) + g_n with
// a_t = ω̇ × r_{A/P}, a_n = ω × (ω × r_{A/P}) (eq. 2.24–2.25, r_{A/P} = −lever arm), i.e. through the input
// a of eq. 4.5; the camera measures the tip directly, so H (eq. 4.8) needs no lever arm.
//
// Model (eq. 4.2–4.8), T = IMU interval:
//   ṙ = v,   v̇ = C(q) a + g_n + C η1,   q̇ = ½ Λ(ω) q + ½ Q(q) [0; η2]
//   F = ∂f/∂X = [0 I 0; 0 0 ∂(Ca)/∂q; 0 0 ½Λ]                                          (eq. 4.6, 4.7)
//   z = [r̃; ṽ] = H X + n,  H = [I 0 0; 0 I 0]  (velocity differentiated from vision, eq. 4.4, 4.8)
// Prediction (eq. 4.9): mean by the mechanization (thesis_ekf_mechanization.hpp),
//   P ← Φ P Φᵀ + G R Gᵀ T,   Φ = I + F T,   G R Gᵀ = blockdiag(0, C R1 Cᵀ, ¼ Q(q) [0; R2] Q(q)ᵀ).
// Update (eq. 4.9): K = P Hᵀ (S + H P Hᵀ)⁻¹, X ← X + K (z − h(X)), P ← P − K H P.
//
// Modes (§4.3). switch: "the estimation of the state variables is corrected whenever the measurement of the
// vision system is available. Otherwise, the states are estimated only based on the SDINS." continuous: the
// thesis does not define it beyond the contrast ("the camera path is traced smoothly"); it is read here as
// the update being run continuously, at every IMU step, with the latest frame held. Two readings of the
// held frame's noise (ContinuousNoise):
//   kContinuousTime (default) — the frame is a sample of a continuous-time measurement: its per-frame
//     covariance S is a noise density S·T_v, i.e. S·T_v/T_i per IMU step, applied at most T_v/T_i times
//     (T_v the last frame interval, T_i the IMU interval). One frame then carries the information of one
//     frame, spread over the interval instead of applied at once.
//   kFrameNoise — S at every step for up to continuous_hold_limit_s: one frame counts as T_v/T_i
//     independent fixes (the filter becomes overconfident; docs/fusion-thesis.md has the figures).
// With align_measurement_time the prediction is referred to the frame's time, so the held frame keeps
// anchoring the tip where it was seen; without, it drags the estimate back to where the tip was.
//
// Deviations from the thesis, each the minimum needed (docs/fusion-thesis.md has the list and figures):
//  1. eq. 4.7: two typos corrected (thesis_ekf_equations.hpp).
//  2. eq. 4.9 writes P̃ = F P Fᵀ + G R Gᵀ with the continuous Jacobian F; that would collapse P (F has a zero
//     diagonal). The transition used is Φ = I + F T, the first-order exp(F T) of the thesis' own eq. 4.11,
//     and the continuous noise is integrated over the step (G R Gᵀ T).
//  3. q is normalized after each update and its covariance projected onto the unit sphere's tangent
//     (P ← M P Mᵀ, M = blockdiag(I, I − q qᵀ)); the thesis does neither, and |q| drifts without it.
//  4. The measurement noise of [r̃, ṽ] is derived from the frame covariances (thesis_ekf_vision.hpp)
//     rather than one S for both.
//  5. Optional measurement-time alignment (ThesisFilterOptions::align_measurement_time).
// The camera measurement is applied at the filter's current time (no replay), as the interface allows.
#include "tiptrack/fusion/thesis_ekf_equations.hpp"
#include "tiptrack/fusion/thesis_ekf_history.hpp"
#include "tiptrack/fusion/thesis_ekf_mechanization.hpp"
#include "tiptrack/fusion/thesis_ekf_options.hpp"
#include "tiptrack/fusion/thesis_ekf_vision.hpp"
#include "tiptrack/fusion/tip_filter.hpp"

namespace tiptrack::fusion {

enum class ThesisEkfMode { kContinuous, kSwitch };

/// continuous mode: the noise of the held frame at each IMU step (header).
enum class ContinuousNoise { kContinuousTime, kFrameNoise };

struct ThesisEkfOptions {
  ThesisEkfMode mode = ThesisEkfMode::kSwitch;
  ThesisFilterOptions filter;
  ContinuousNoise continuous_noise = ContinuousNoise::kContinuousTime;
  /// continuous mode: the held frame is re-used for at most this long after its time stamp, s.
  double continuous_hold_limit_s = 0.25;
};

class ThesisEkf final : public TipFilter {
 public:
  static constexpr int kStateSize = 10;  ///< [r (3), v (3), q (4)]
  using StateVector = Eigen::Matrix<double, kStateSize, 1>;
  using Covariance = Eigen::Matrix<double, kStateSize, kStateSize>;

  /// Throws std::invalid_argument for non-positive noise densities or hold limit, or invalid strapdown options.
  explicit ThesisEkf(const ThesisEkfOptions& options);

  const char* name() const override { return options_.mode == ThesisEkfMode::kContinuous ? "continuous" : "switch"; }
  void reset(const TipInitialState& initial) override;
  void propagate(const ImuIncrement& increment) override;
  UpdateOutcome update_tip_position(const TipPositionMeasurement& measurement) override;
  TipEstimate estimate() const override;
  double last_nis() const override { return last_nis_; }
  int last_nis_dof() const override { return last_nis_dof_; }

  const StateVector& state() const { return x_; }
  const Covariance& covariance() const { return p_; }
  const ThesisEkfOptions& options() const { return options_; }
  /// Number of Kalman updates applied (continuous mode: one per IMU step while a frame is held).
  long update_count() const { return update_count_; }

  /// Φ = I + F T with F of eq. 4.6–4.7 at q (start of the step), tip specific force a and rate ω.
  static Covariance transition_matrix(const Vec4& q, const Vec3& tip_specific_force_b, const Vec3& omega_b, double dt);
  /// G R Gᵀ T of eq. 4.3 over a step.
  static Covariance process_noise(const Vec4& q, const ThesisNoise& noise, double dt);

 private:
  template <int N>
  UpdateOutcome apply(const ThesisVisionMeasurement& measurement, double noise_scale);
  UpdateOutcome apply_measurement(const ThesisVisionMeasurement& measurement, double noise_scale);

  ThesisEkfOptions options_;
  ThesisMechanization mechanization_;
  ThesisVisionDifferentiator vision_;
  std::int64_t t_ns_ = 0;
  StateVector x_ = StateVector::Zero();
  Covariance p_ = Covariance::Identity();
  PredictionHistory history_;  // [r; v] predictions, for align_measurement_time
  bool has_held_ = false;
  ThesisVisionMeasurement held_;
  int held_uses_left_ = 0;          // kContinuousTime: applications of the held frame still due
  double held_noise_scale_ = 1.0;   // its noise factor
  std::int64_t last_frame_t_ns_ = 0;
  bool has_last_frame_ = false;
  double imu_dt_ = 0.0;             // last IMU interval
  double last_nis_;
  int last_nis_dof_ = 0;
  long update_count_ = 0;
};

}  // namespace tiptrack::fusion
