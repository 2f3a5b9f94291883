#pragma once
// Posterior Cramér–Rao bound of the ESKF's model along the true trajectory (Tichavský, Muravchik & Nehorai,
// IEEE TSP 46(5), 1998), projected to the tool tip, and the per-run efficiency figure.
//
// For x_{k+1} = f_k(x_k) + w_k, w_k ~ N(0, Q_k), z_k = h_k(x_k) + ν_k, ν_k ~ N(0, R_k), the information
// matrix J_k of the state obeys
//   J_{k+1} = D22_k − D21_k (J_k + D11_k)⁻¹ D12_k,
//   D11 = E[Φᵀ Q⁻¹ Φ],  D12 = D21ᵀ = −E[Φᵀ] Q⁻¹,  D22 = Q⁻¹ + E[Hᵀ R⁻¹ H],
// with Φ = ∂f/∂x and H = ∂h/∂x. Evaluated along one true trajectory (the expectations become the Jacobians at
// the true state), and by the matrix inversion lemma, this is
//   J_{k+1} = (Q + Φ J_k⁻¹ Φᵀ)⁻¹ + Hᵀ R⁻¹ H,
// i.e. the Kalman covariance recursion on the TRUE state's Jacobians, without gating. We propagate B = J⁻¹ in
// that form (Φ B Φᵀ + Q, then the information update in Joseph form with the optimal gain, the kernels of
// eskf_covariance.hpp), because Q is singular in the constant blocks (scale factors, lever arm) and the
// information form would need Q⁻¹; test_eskf_pcrb checks the literal recursion against it.
// Φ, Q and H are those of eskf_model.hpp, with the true attitude, the exact increments, the true rates and
// the true lever arm; the noise is the filter's (EskfOptions::noise), the initial information
// P₀⁻¹ from the same sigmas as Eskf::reset. Measurements are assigned to their nearest epoch, as the filter
// does. The bound on the tip: B_tip = T B Tᵀ with T = ∂p_tip/∂δx at the truth (eskf_state.hpp).
// Efficiency of a run: achieved tip RMS / √(mean over epochs of trace B_tip) (1 = efficient).
//
// Delayed measurements (PcrbDelivery). A fix exposed at epoch e but delivered at epoch D > e (camera
// latency) cannot inform any output before D. The estimator that replays it (eskf.hpp) is, at each epoch k,
// the on-time estimator given the measurements delivered by k; so is its bound. With delivery in exposure
// order (a constant latency), the measurements pending at k are exactly those exposed from the oldest pending
// one's epoch e* on, so the bound at k is B⁻(e*) — the bound just before the updates at e* — propagated
// through e* + 1 … k without updates. The recursion keeps one such branch per pending exposure epoch (at most
// ⌈latency · camera rate⌉ + 1 at a time) and reports the oldest; B itself still takes every update at its
// exposure epoch. Without delivery epochs (or with D = e) the bound is the on-time one.
// Validated in test_eskf_pcrb.cpp: zero latency gives the on-time bound exactly; a latency longer than the
// run gives the prior propagated without any update.
#include "tiptrack/fusion/eskf_options.hpp"
#include "tiptrack/fusion/tip_filter.hpp"

#include <vector>

namespace tiptrack::fusion {

/// The true trajectory at the IMU epochs.
struct PcrbTruth {
  std::vector<ImuIncrement> increments;  ///< exact (error-free) increments; increments[k−1] ends at epoch k
  std::vector<KinematicState> imu;       ///< true state of the IMU point at epochs 0..N (N = increments.size())
};

struct PcrbResult {
  std::vector<std::int64_t> t_ns;  ///< epochs 0..N
  std::vector<Mat3> tip_position;  ///< bound on the tip-position error covariance (m²)
  std::vector<Mat3> attitude;      ///< bound on the attitude error covariance (rad²)
};

/// Delivery epochs (indices 0..N of PcrbTruth::imu) of the measurements, same indexing as tips / shafts; an
/// empty vector means every measurement of that kind is delivered at its exposure epoch.
struct PcrbDelivery {
  std::vector<std::int64_t> tip_epoch;
  std::vector<std::int64_t> shaft_epoch;
};

/// Throws std::invalid_argument if imu.size() != increments.size() + 1, or if a non-empty delivery vector's
/// size differs from its measurements'.
PcrbResult posterior_cramer_rao_bound(const EskfOptions& options, const TipInitialState& initial,
                                      const PcrbTruth& truth, const std::vector<TipPositionMeasurement>& tips,
                                      const std::vector<ShaftDirectionMeasurement>& shafts,
                                      const PcrbDelivery& delivery = {});

/// achieved_rms / √(mean trace bound); bounds from `first` on (skip a start-up transient if wanted).
double pcrb_efficiency(double achieved_tip_rms_m, const std::vector<Mat3>& tip_bounds, std::size_t first = 0);

}  // namespace tiptrack::fusion
