#pragma once
// The thesis' modified EKF (Parnian 2008, §4.2, "proposed EKF" of Table 8): it estimates how much the tip
// position and velocity change over one IMU step and adds that to the previous estimate.
//
// State X = [Δr, Δv, q] (eq. 4.13), Δr_{k+1} = r_{k+1} − r_k, Δv_{k+1} = v_{k+1} − v_k of the TOOL TIP (as in
// §4.1, the lever arm enters through a = f − a_t − a_n, eq. 4.12); the output is r_{k+1} = r_k + Δr_{k+1},
// v_{k+1} = v_k + Δv_{k+1}. With T = T_i the IMU interval and C_k = C_b^n(q_k):
//   Δr_{k+1} = Δr_k + T Δv_k                                                          (eq. 4.14)
//   Δv_{k+1} = Δv_k + T (C_k a_k − C_{k−1} a_{k−1}) = Δv_k + T (ΔC_k a_{k−1} + C_k Δa_k)  (eq. 4.15)
//   q_{k+1}  = (I + ½ T Λ) q_k                                                         (eq. 4.12)
// so g_n cancels from the recursion (§4.2: "the effect of the gravitational force is removed in the
// state-space model"); it enters once, in the first step, which is eq. 4.12 itself (Δr_1 = T v_0,
// Δv_1 = T (C_0 a_0 + g_n)). The mean uses the mechanization's increments (thesis_ekf_mechanization.hpp):
// Δr_{k+1} = Δr_k + (d_r,k+1 − d_r,k), Δv_{k+1} = Δv_k + (d_v,k+1 − d_v,k) with d the step increments of
// the tip from the current estimate; for kFirstOrder that is eq. 4.14–4.15 exactly (d_r = T v, d_v =
// T(C a + g_n)), for kStrapdown their exact-integration counterpart.
//
// Linearization (eq. 4.19–4.23): Φ = I + T F, F = [0 I 0; 0 0 ∂(ΔC a + C Δa)/∂q; 0 0 ½Λ], with
// ΔC = C_k − C_{k−1} written through C_k (eq. 4.21), so that an attitude error of q_k is also one of C_{k−1}.
// Measurement (eq. 4.24–4.27): the CHANGE of the vision measurement between frames l−1 and l (frame interval
// T_v = t_l − t_{l−1}), scaled to one IMU step, observes the per-step changes — "this technique assumes
// that the rate of the changes in state variables is constant from one frame to another frame" (§4.3):
//   Δz_r = (T_i/T_v)(r̃_l − r̃_{l−1})          ≈ Δr   (held at the frames' midpoint)
//   Δz_v = (T_i/T_v')(ṽ_l − ṽ_{l−1})         ≈ Δv   (ṽ the chords of eq. 4.24, T_v' their epochs' spacing)
//   H = [I 0 0; 0 I 0]                                                                  (eq. 4.25)
// with noise 2S (eq. 4.27): S the noise of the vision z̃ = [r̃; ṽ] (thesis_ekf_vision.hpp) scaled like the
// measurement, and 2 for the difference of two such measurements (the text around Fig. 74). The first
// frame gives no difference (the update returns kIgnored), the second a position difference only.
// The position is never compared with vision directly: the output is the sum of the estimated changes,
// anchored only through them (vision differences telescope; IMU noise integrated through Δv does not).
// The update runs when a frame arrives (the thesis gives no continuous variant for this filter).
//
// Deviations, each the minimum needed for the equations to be consistent (docs/fusion-thesis.md):
//  1. eq. 4.20, 4.23: the two typos of eq. 4.7 (thesis_ekf_equations.hpp).
//  2. eq. 4.21 prints ΔC = −T_i C Ω; from eq. 2.38 (Ċ = C Ω) and ΔC_k = C_k − C_{k−1} it is +T_i C Ω, so
//     eq. 4.22 is ∂(ΔC a)/∂q = +T_i ∂(C α)/∂q. With the printed sign the Jacobian fails the numerical check.
//  3. The line after 4.22, α = Ω a: rows 2 and 3 are misprinted; α = ω × a is used (ω, a of step k−1, the
//     interval over which ΔC_k accrues; with unequal intervals the T_i factors are the two steps' own).
//  4. eq. 4.15–4.16 give the Δv input noise as (ΔC + 2C) η, i.e. a variance ≈ 4 R. The difference of two
//     independent samples has variance 2 R — what the text around Fig. 74 says — so the Δv noise is
//     2 C R Cᵀ T (velocity_noise_factor). The correlation of successive differences is ignored, as there.
//  5. eq. 4.25 and 4.26 disagree on H ([I 0 0; 0 I 0; 0 0 0] versus [0 I 0; 0 I 0; 0 0 0]), and the line
//     between them, Δv_{k+1} = T_i/(2T_v)(Δr_{k+1} − Δr_k), is not dimensionally consistent (m/s against m
//     if Δr is a position change). It is read as the scaling of vision differences to one IMU step, and
//     Δz_v = (T_i/T_v')(ṽ_l − ṽ_{l−1}) is used; eq. 4.25's H is used, since with 4.26's both rows observe
//     Δv and Δr (the per-step position change) would never be measured.
//  6. After an update that rotates q_k by δ, the stored C_{k−1} a_{k−1} is rotated by δ as well (consistent
//     with 2.): otherwise the next Δv would jump by T δ × (C a), gravity included — exactly the term the
//     Δ formulation removes.
//  7. As for §4.1: Φ = I + F T rather than F; q normalized with its covariance projected.
//  8. Optional (ThesisFilterOptions::align_measurement_time, on by default): the measured changes are
//     compared with the filter's own [Δr; Δv] at their epochs (the frames' midpoint for Δz_r, the mean of
//     the chords' epochs for Δz_v; each Δ of the history held at its step's midpoint), with H gaining −δ I
//     in the Δv columns for Δz_r (dΔr/dt = T_i a = Δv). Off = the thesis' "constant from frame to frame":
//     the half-frame lag of Δz_r and the frame lag of Δz_v then stay.
// Output covariance: the model has no covariance for r itself (only for its one-step change Δr), so the
// estimate's tip_position_covariance is NaN; the attitude covariance is P_qq's.
#include "tiptrack/fusion/thesis_ekf_equations.hpp"
#include "tiptrack/fusion/thesis_ekf_history.hpp"
#include "tiptrack/fusion/thesis_ekf_mechanization.hpp"
#include "tiptrack/fusion/thesis_ekf_options.hpp"
#include "tiptrack/fusion/tip_filter.hpp"

namespace tiptrack::fusion {

struct ModifiedEkfOptions {
  ThesisFilterOptions filter;
  double measurement_noise_factor = 2.0;  ///< the 2 of eq. 4.27's 2S
  double velocity_noise_factor = 2.0;     ///< Δv input noise = factor · C R1 Cᵀ (deviation 4)
};

class ModifiedEkf final : public TipFilter {
 public:
  static constexpr int kStateSize = 10;  ///< [Δr (3), Δv (3), q (4)]
  using StateVector = Eigen::Matrix<double, kStateSize, 1>;
  using Covariance = Eigen::Matrix<double, kStateSize, kStateSize>;

  explicit ModifiedEkf(const ModifiedEkfOptions& options);

  const char* name() const override { return "modified"; }
  void reset(const TipInitialState& initial) override;
  void propagate(const ImuIncrement& increment) override;
  UpdateOutcome update_tip_position(const TipPositionMeasurement& measurement) override;
  TipEstimate estimate() const override;
  double last_nis() const override { return last_nis_; }
  int last_nis_dof() const override { return last_nis_dof_; }

  const StateVector& state() const { return x_; }
  const Covariance& covariance() const { return p_; }

  /// ∂(ΔC a_{k−1} + C Δa)/∂q · T of eq. 4.19–4.23 (deviations 2, 3) for one step: q = q_k, a = a_k,
  /// a_previous = a_{k−1}, omega_previous = ω of step k−1, dt = T of this step, previous_dt = of step k−1.
  static Mat34 velocity_attitude_jacobian(const Vec4& q, const Vec3& a, double dt, const Vec3& a_previous,
                                          const Vec3& omega_previous, double previous_dt);
  /// Φ = I + T F of eq. 4.19.
  static Covariance transition_matrix(const Vec4& q, const Vec3& a, const Vec3& omega, double dt,
                                      const Vec3& a_previous, const Vec3& omega_previous, double previous_dt);

 private:
  UpdateOutcome update_with_frame(const TipPositionMeasurement& measurement);
  template <int N>
  UpdateOutcome apply(const Eigen::Matrix<double, N, 1>& innovation, const Eigen::Matrix<double, N, kStateSize>& h,
                      const Eigen::Matrix<double, N, N>& noise);

  ModifiedEkfOptions options_;
  ThesisMechanization mechanization_;
  TipPositionMeasurement frames_[3];  // [0] newest
  int frame_count_ = 0;
  TipInitialState initial_;
  std::int64_t t_ns_ = 0;
  StateVector x_ = StateVector::Zero();
  Covariance p_ = Covariance::Identity();
  Vec3 position_n_ = Vec3::Zero(), velocity_n_ = Vec3::Zero();  // r_k, v_k (outputs)
  bool has_previous_step_ = false;
  double previous_dt_ = 0.0;
  Vec3 previous_delta_position_ = Vec3::Zero();  // d_r,k
  Vec3 previous_delta_velocity_ = Vec3::Zero();  // d_v,k
  Vec3 previous_specific_force_b_ = Vec3::Zero();  // a_{k−1}
  Vec3 previous_omega_b_ = Vec3::Zero();           // ω of step k−1
  PredictionHistory history_;  // [Δr; Δv] at their steps' midpoints, for align_measurement_time
  double last_nis_;
  int last_nis_dof_ = 0;
};

}  // namespace tiptrack::fusion
