#pragma once
// Covariance arithmetic of the error-state EKF on the fixed-size 25×25 storage, with the active dimension
// n: the core 15 states with 15×15 kernels, any other layout with the 25×25 ones (the states beyond n are
// zero and stay zero). Fixed-size Eigen types throughout, no allocation.
//
// Propagation P ← Φ P Φᵀ + Q exploits the block structure of Φ (eskf_model.hpp): with W = P_{:,φ} Φ_vφᵀ +
// P_{:,ba} Φ_v,baᵀ (+ P_{:,sa} Φ_v,saᵀ) and A = P_{:,bg} Φ_φ,bgᵀ (+ P_{:,sg} Φ_φ,sgᵀ), the product P Φᵀ is
//   col p += h (col v + ½ W),  col v += W,  col φ += A,  bias columns × decay
// done in place in that order (each line reads only columns not yet changed); the same on rows gives Φ(PΦᵀ).
// That is ≈ 4 n×3×3 products per pass instead of the 2 n³ of a dense product.
//
// Update in Joseph form, P ← (I − KH) P (I − KH)ᵀ + K R Kᵀ, evaluated as
//   A = P − K (P Hᵀ)ᵀ,   P ← A − (A Hᵀ) Kᵀ + K R Kᵀ
// (the same product, associated so that no n×n matrix is multiplied by another), then symmetrised.
#include "tiptrack/fusion/eskf_model.hpp"
#include "tiptrack/fusion/eskf_state.hpp"

namespace tiptrack::fusion {

/// P ← Φ P Φᵀ + Q on the active n×n block.
void propagate_covariance(EskfMatrix& covariance, const EskfTransition& transition, const EskfProcessNoise& noise,
                          const EskfLayout& layout);

/// S = H P Hᵀ + R and NIS = yᵀ S⁻¹ y of a linearised measurement (NaN if S is not positive definite).
template <int M>
double innovation_nis(const EskfMatrix& covariance, const EskfLinearMeasurement<M>& measurement, int dimension);

/// Joseph-form update of P; returns the error estimate δx = K y (entries beyond n zero).
template <int M>
EskfVector joseph_update(EskfMatrix& covariance, const EskfLinearMeasurement<M>& measurement, int dimension);

/// P ← G P Gᵀ, G_φφ = I + ½[δφ×] (the reset after injecting δφ).
void reset_after_injection(EskfMatrix& covariance, const Vec3& injected_attitude, int dimension);

/// P ← (P + Pᵀ)/2 on the active block.
void symmetrize(EskfMatrix& covariance, int dimension);

/// to's active n×n block ← from's (the rest of `to` is left as it is).
void copy_active_block(const EskfMatrix& from, EskfMatrix& to, int dimension);

}  // namespace tiptrack::fusion
