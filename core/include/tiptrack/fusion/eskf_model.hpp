#pragma once
// The linearised model of TipTrack's error-state EKF: continuous error dynamics F, noise input G, their
// discretisation Φ, Q over one IMU interval, and the measurement Jacobians H. Shared by the filter (eskf.hpp),
// the smoother (rts_smoother.hpp) and the Cramér–Rao bound (pcrb.hpp). Notation in eskf_state.hpp.
//
// ── Sensor model assumed by the filter (on the increments after calibration) ─────────────────────────────
//   ω_m = (I + S_g) ω + b_g + n_g,   f_m = (I + S_a) f + b_a + n_a,   S = diag(s),  n white (N_g, N_a).
// The nominal mechanization (nav::TipNavigator, unchanged) is fed the corrected increments
//   Δθ̂ = D_g (Δθ_m − b̂_g h),  Δv̂ = D_a (Δv_m − b̂_a h),  D = (I + Ŝ)⁻¹,
// so that, to first order, ω = ω̂ − D_g (δb_g + diag(ω̂) δs_g + n_g) and f = f̂ − D_a (δb_a + diag(f̂) δs_a + n_a)
// (expand D_true = D − D δS D).
//
// ── Continuous error dynamics ─────────────────────────────────────────────────────────────────────────
//   δṗ = δv
//   δv̇ = −[f_n×] φ − Ĉ D_a (δb_a + diag(f̂) δs_a + n_a),      f_n = Ĉ f̂
//        (v̇ = C f + g with C = (I + [φ×]) Ĉ and f = f̂ − δf: δv̇ = φ × f_n − Ĉ δf)
//   φ̇  = −Ĉ D_g (δb_g + diag(ω̂) δs_g + n_g)
//        (Ċ = C[ω×] for both C and Ĉ gives [φ̇×] Ĉ = −Ĉ [δω×] = −[(Ĉ δω)×] Ĉ)
//   δḃ = −δb/T + w_b (BiasModel::kGaussMarkov) or w_b (kRandomWalk);  δṡ = w_s;  δṫ_d = w_t;  δṙ = w_r.
// The lever arm and the time offset do not enter the IMU-point dynamics; they enter the measurements.
// In the form δẋ = F δx + G w, w = [n_a, n_g, w_bg, w_ba, w_sg, w_sa, w_td, w_r] (white, densities in
// EskfNoise): G_v,na = −Ĉ D_a, G_φ,ng = −Ĉ D_g, and I from each random-walk input to its own state.
//
// ── Discretisation over (t_{k−1}, t_k], h = t_k − t_{k−1} ───────────────────────────────────────────────
// Ĉ and f_n are held at the interval's mean C̄ = ½(C_{k−1} + C_k), with f_n h = C̄ Δv̂ =: Δv_n and ω̂ h = Δθ̂
// (the increments the mechanization used, StrapdownStep). Φ = exp(F h) to second order in the δp rows
// (the double integral) and to first order elsewhere:
//   Φ_pv = h I,  Φ_pφ = ½ h Φ_vφ,  Φ_p,ba = ½ h Φ_v,ba,  Φ_p,sa = ½ h Φ_v,sa
//   Φ_vφ = −[Δv_n×],  Φ_v,ba = −C̄ D_a h,  Φ_v,sa = −C̄ D_a diag(Δv̂)
//   Φ_φ,bg = −C̄ D_g h,  Φ_φ,sg = −C̄ D_g diag(Δθ̂)
//   Φ_bb = e^{−h/T} I (GM) or I,  all other diagonal blocks I.
// (The omitted second-order products, e.g. ½h² F_vφ F_φ,bg, change the covariance by a relative O(h/t):
// a product of first-order steps converges to exp(F t).) With C̄ a rotation to O(h²), Ĉ D N² Dᵀ Ĉᵀ = N² D²,
// and the white noise gives, per step,
//   Q_vv = N_a² h I,  Q_pv = N_a² h²/2 I,  Q_pp = N_a² h³/3 I   (velocity random walk integrated once more)
//   Q_φφ = N_g² h I
//   Q_bb = q_b h I with q_b the drift density² (GM: 2σ²/T + K², its exact discrete (1 − e^{−2h/T}) σ² to
//   O(h)), and q h for the scale factors, time offset and lever arm.
// (D ≈ I in Q: the scale errors are ≤ 1 %, their effect on Q ≤ 2 %.)
//
// ── Tip position measurement (triangulated, covariance R) ──────────────────────────────────────────────
// A frame set time-stamped t_m (camera clock) shows the tip at the IMU-clock instant t = t_m + t_d. It is
// applied at the nearest IMU epoch t_k, Δ = t_m + t̂_d − t_k (|Δ| ≤ h/2 unless extrapolating past the newest
// epoch), with the second-order expansion of the tip about t_k:
//   ẑ = p̂ + Ĉ r̂ + Δ v̂_P + ½ Δ² â_P,   v̂_P = v̂ + Ĉ (ω̂ × r̂),  â_P the tip acceleration over the last interval
//   H_p = I,  H_v = Δ I,  H_φ = −[(Ĉ r̂ + Δ Ĉ (ω̂ × r̂))×],  H_bg = Δ Ĉ [r̂×] D_g,  H_sg = H_bg diag(ω̂),
//   H_td = v̂_P + Δ â_P,  H_r = Ĉ (I + Δ [ω̂×])
// (the ½Δ² term is left out of H: its derivatives are O(Δ²) of the above). At 0.5 m/s, 1 ms of time
// offset is 0.5 mm (DESIGN.md §5), which is why t_d is an optional state.
//
// ── Shaft direction measurement (unit vector d, rank-2 covariance R) ───────────────────────────────────
//   d = C u (u = the shaft axis in body axes, EskfOptions::shaft_axis_b), predicted ẑ = unit(Ĉ (u + Δ ω̂ × u)),
//   H_φ = −[ẑ×],  H_bg = Δ Ĉ [u×] D_g,  H_td = Ĉ (ω̂ × u).
// R and HPHᵀ are both singular along ẑ, so the update is made in the tangent plane: with B (3×2) an
// orthonormal basis perpendicular to ẑ, y = Bᵀ (d − ẑ), H₂ = Bᵀ H, R₂ = Bᵀ R B (2 degrees of freedom).
//
// ── Injection and reset ────────────────────────────────────────────────────────────────────────────────
// After an update δx̂ is injected (eskf_state.hpp, q ← exp(δφ) ⊗ q̂) and the error is reset to zero. The
// attitude error relative to the new nominal is φ⁺ = log(exp(φ) exp(−δφ)) ≈ (φ − δφ) + ½ δφ × φ, so
// P ← G P Gᵀ with G = I except G_φφ = I + ½[δφ×] (Solà 2017, eq. 287, written for a global error).
#include "tiptrack/fusion/eskf_options.hpp"
#include "tiptrack/fusion/eskf_state.hpp"
#include "tiptrack/nav/strapdown.hpp"

namespace tiptrack::fusion {

/// The non-identity blocks of Φ for one interval (names: row block, column block; see above).
struct EskfTransition {
  double h = 0.0;
  Mat3 v_att = Mat3::Zero();
  Mat3 v_accel_bias = Mat3::Zero();
  Mat3 v_accel_scale = Mat3::Zero();
  Mat3 att_gyro_bias = Mat3::Zero();
  Mat3 att_gyro_scale = Mat3::Zero();
  double gyro_bias_decay = 1.0;
  double accel_bias_decay = 1.0;
};

/// Per-step process noise variances (the isotropic blocks of Q).
struct EskfProcessNoise {
  double position = 0.0, position_velocity = 0.0, velocity = 0.0, attitude = 0.0;
  double gyro_bias = 0.0, accel_bias = 0.0, gyro_scale = 0.0, accel_scale = 0.0;
  double time_offset = 0.0, lever_arm = 0.0;
};

/// Φ's blocks from the increments the mechanization used in its last step and the nominal scale factors.
EskfTransition eskf_transition(const nav::StrapdownStep& step, const EskfNominal& nominal, const EskfNoise& noise);

EskfProcessNoise eskf_process_noise(double h, const EskfNoise& noise);

/// Φ written out (n × n in the top-left corner, identity beyond): for the smoother and the tests.
EskfMatrix dense_transition(const EskfTransition& transition, const EskfLayout& layout);
/// Q written out.
EskfMatrix dense_process_noise(const EskfProcessNoise& noise, const EskfLayout& layout);

/// A linearised measurement: residual y = z − ẑ, Jacobian H (M × 25, zero beyond n), noise R.
template <int M>
struct EskfLinearMeasurement {
  Eigen::Matrix<double, M, 1> residual = Eigen::Matrix<double, M, 1>::Zero();
  Eigen::Matrix<double, M, kEskfMaxStates> jacobian = Eigen::Matrix<double, M, kEskfMaxStates>::Zero();
  Eigen::Matrix<double, M, M> noise = Eigen::Matrix<double, M, M>::Identity();
};

/// Tip position z (NED, m) with covariance R, Δ = t_m + t̂_d − t_k seconds from the nominal's epoch.
EskfLinearMeasurement<3> tip_position_measurement(const EskfNominal& nominal, const EskfLayout& layout,
                                                  const Vec3& measured, const Mat3& covariance, double delta_s);

/// Shaft direction d (unit, NED) with rank-2 covariance R, in the tangent plane of the prediction.
EskfLinearMeasurement<2> shaft_direction_measurement(const EskfNominal& nominal, const EskfLayout& layout,
                                                     const Vec3& shaft_axis_b, const Vec3& measured_direction,
                                                     const Mat3& covariance, double delta_s);

}  // namespace tiptrack::fusion
