#pragma once
// The measurement step shared by the thesis' filters (eq. 4.8–4.9 and 4.25–4.27): the vision measurement
// model referred to the filter's time, the Kalman update as the thesis writes it, and the quaternion
// normalization that the thesis leaves out. Fixed-size Eigen throughout (no allocation per update).
#include "tiptrack/fusion/thesis_ekf_equations.hpp"
#include "tiptrack/fusion/thesis_ekf_history.hpp"
#include "tiptrack/fusion/thesis_ekf_options.hpp"
#include "tiptrack/fusion/thesis_ekf_vision.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Core>

namespace tiptrack::fusion {

/// Throws std::invalid_argument naming `where` and the field for non-positive noise densities or
/// velocity baseline, a negative model σ or gate, or invalid strapdown options.
void validate_thesis_filter_options(const ThesisFilterOptions& options, const char* where);

/// The vision measurement against a tip state (r, v): innovation, H on the [r, v] (or [Δr, Δv]) columns,
/// and noise; N = 3 (position) or 6 (position and velocity).
template <int N>
struct ThesisMeasurementModel {
  Eigen::Matrix<double, N, 1> innovation;
  Eigen::Matrix<double, N, 6> h_position_velocity;
  Eigen::Matrix<double, N, N> noise;
};

/// h(X) and H of eq. 4.8 for a frame measured at t_m (velocity at t_v), against the filter's state (r, v) at
/// t_ns. With a history (ThesisFilterOptions::align_measurement_time) the prediction is the filter's own at
/// t_m and t_v (thesis_ekf_history.hpp; outside its span r − v δ and v), and H = [I, −δ I; 0, I] with
/// δ = t_ns − t_m (the error model of the history); without, the measurement is taken to hold at t_ns.
template <int N>
ThesisMeasurementModel<N> thesis_measurement_model(const ThesisVisionMeasurement& m, std::int64_t t_ns,
                                                   const Vec3& r, const Vec3& v, const PredictionHistory* history) {
  static_assert(N == 3 || N == 6, "position, or position and velocity");
  ThesisMeasurementModel<N> model;
  model.h_position_velocity.setZero();
  Vec3 predicted_r = r, predicted_v = v;
  double delta = 0.0;
  PredictionHistory::Entry past;
  if (history) {
    delta = ns_to_seconds(t_ns - m.position_t_ns);
    predicted_r = history->value_at(m.position_t_ns, past) ? Vec3(past.head<3>()) : Vec3(r - v * delta);
  }
  model.innovation.template head<3>() = m.position_n - predicted_r;
  model.h_position_velocity.template block<3, 3>(0, 0).setIdentity();
  model.h_position_velocity.template block<3, 3>(0, 3) = -delta * Mat3::Identity();
  if constexpr (N == 6) {
    if (history && history->value_at(m.velocity_t_ns, past)) predicted_v = past.tail<3>();
    model.innovation.template tail<3>() = m.velocity_n - predicted_v;
    model.h_position_velocity.template block<3, 3>(3, 3).setIdentity();
  }
  model.noise = m.covariance.template topLeftCorner<N, N>();
  return model;
}

template <int S>
struct KalmanUpdateResult {
  bool accepted = false;
  double nis = 0.0;
};

/// Thesis eq. 4.9 update: K = P Hᵀ (R + H P Hᵀ)⁻¹, x ← x + K ν, P ← P − K H P (symmetrized). With a positive
/// `gate`, an innovation whose NIS exceeds it is rejected and nothing changes.
template <int N, int S>
KalmanUpdateResult<S> kalman_update(Eigen::Matrix<double, S, 1>& x, Eigen::Matrix<double, S, S>& p,
                                    const Eigen::Matrix<double, N, S>& h, const Eigen::Matrix<double, N, 1>& innovation,
                                    const Eigen::Matrix<double, N, N>& noise, double gate) {
  KalmanUpdateResult<S> result;
  const Eigen::Matrix<double, N, S> hp = h * p;
  const Eigen::Matrix<double, N, N> innovation_covariance = hp * h.transpose() + noise;
  const Eigen::LDLT<Eigen::Matrix<double, N, N>> ldlt(innovation_covariance);
  result.nis = innovation.dot(ldlt.solve(innovation));
  if (gate > 0.0 && !(result.nis <= gate)) return result;
  const Eigen::Matrix<double, S, N> gain = ldlt.solve(hp).transpose();  // P Hᵀ S⁻¹ (P, S symmetric)
  x += gain * innovation;
  p -= gain * hp;
  p = 0.5 * (p + p.transpose());
  result.accepted = true;
  return result;
}

/// q ← q/|q| for the 4 states at `offset`, with P ← M P Mᵀ, M = I except (I − q̂ q̂ᵀ)/|q| on the q block (the
/// Jacobian of the normalization): keeps P on the tangent of the unit sphere.
template <int S>
void normalize_quaternion_block(Eigen::Matrix<double, S, 1>& x, Eigen::Matrix<double, S, S>& p, int offset) {
  const double norm = x.template segment<4>(offset).norm();
  const Vec4 q = x.template segment<4>(offset) / norm;
  x.template segment<4>(offset) = q;
  const Mat4 projection = (Mat4::Identity() - q * q.transpose()) / norm;
  // P ← M P Mᵀ with M = blockdiag(I, projection, I): rows then columns of the q block.
  p.template middleRows<4>(offset) = (projection * p.template middleRows<4>(offset)).eval();
  p.template middleCols<4>(offset) = (p.template middleCols<4>(offset) * projection.transpose()).eval();
  p = 0.5 * (p + p.transpose());
}

}  // namespace tiptrack::fusion
