#pragma once
// First-order Gauss–Markov (GM) processes for the in-run bias instability, and their Allan deviation.
//
// A GM process with stationary std σ and correlation time T, ḃ = -b/T + w, E[w w] = q δ, q = 2σ²/T, is
// discretised exactly over a step Δt: b_k = φ b_{k-1} + w_k, φ = exp(-Δt/T), var(w_k) = σ²(1 - φ²).
//
// Its Allan variance (IEEE Std 952, Annex C; with x = τ/T):
//   σ²_A(τ) = (q T² / τ) [1 - (T / 2τ)(3 - 4 e^{-x} + e^{-2x})] = (2σ²/x) [1 - (3 - 4e^{-x} + e^{-2x})/(2x)].
// Setting d/dx = 0 numerically gives the peak σ_A,max = 0.6174·σ at τ = 1.893·T (the often-quoted 0.6165 at
// 1.89·T is the same to rounding). Below the peak σ_A ≈ σ √(2τ/3T) (like a rate random walk), above it
// σ_A ≈ σ √(2T/τ) (like white noise): a single GM has a hump, not the flat floor of flicker noise, so the
// "min ADEV / 0.664" read-out of a total curve (white + GM + RRW) falls in the valley between white noise and
// the hump and under-reads B by 15–30 %. We therefore model bias instability as a bank of n equal-σ
// first-order GM processes with correlation times log-spaced over [T_min, T_max]: the sum of their PSDs
// 2σ²T/(1 + (2πfT)²) approximates the 1/f (flicker) PSD between 1/(2πT_max) and 1/(2πT_min), so the ADEV is
// flat (within ±5 % for 5 processes over two decades) over roughly [2 T_min, T_max]. Each process remains the
// first-order GM that the IMU error model specifies; with n = 1 the bank is the single GM.
#include <cmath>

namespace tiptrack::imu {

/// Allan deviation of a unit-σ first-order GM process with correlation time T, at averaging time τ.
inline double gauss_markov_unit_adev(double tau, double correlation_time) {
  const double x = tau / correlation_time;
  if (x < 1e-4) return std::sqrt(2.0 * x / 3.0);  // series limit, avoids cancellation
  const double bracket = 1.0 - (3.0 - 4.0 * std::exp(-x) + std::exp(-2.0 * x)) / (2.0 * x);
  return std::sqrt(std::max(0.0, 2.0 / x * bracket));
}

/// Correlation time of process `index` (0-based) of a bank log-spaced over [tau_min, tau_max].
inline double gauss_markov_bank_tau(double tau_min, double tau_max, int processes, int index) {
  if (processes <= 1) return std::sqrt(tau_min * tau_max);
  return tau_min * std::pow(tau_max / tau_min, static_cast<double>(index) / (processes - 1));
}

}  // namespace tiptrack::imu
