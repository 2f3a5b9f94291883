// Covariance kernels of the ESKF, fixed-size per active dimension; see eskf_covariance.hpp.
#include "tiptrack/fusion/eskf_covariance.hpp"

#include "tiptrack/common/rotation.hpp"

#include <Eigen/Cholesky>
#include <limits>
#include <stdexcept>
#include <type_traits>

namespace tiptrack::fusion {

namespace {

/// Call f(std::integral_constant<int, N>) with N = 15 for the core layout and N = 25 otherwise: the states
/// beyond the active n are zero in P and in H and stay zero, so the 25-state kernels serve every layout. (One
/// instantiation per n = 15…25 would save ≤ 40 % of the flops for 16…24 states at a tenfold compile time.)
template <typename F>
void with_dimension(int n, F&& f) {
  if (n == kEskfCoreStates) {
    f(std::integral_constant<int, kEskfCoreStates>{});
  } else if (n > kEskfCoreStates && n <= kEskfMaxStates) {
    f(std::integral_constant<int, kEskfMaxStates>{});
  } else {
    throw std::logic_error("ESKF: error-state dimension out of range");
  }
}

/// X ← X Φᵀ by columns (see the header for the order of the in-place steps).
template <int N, typename Block>
void multiply_transition_columns(Block& x, const EskfTransition& t, const EskfLayout& layout) {
  using namespace eskf_index;
  using Cols = Eigen::Matrix<double, N, 3>;
  Cols w = x.template middleCols<3>(kAttitude) * t.v_att.transpose() +
           x.template middleCols<3>(kAccelBias) * t.v_accel_bias.transpose();
  if (layout.accel_scale >= 0) w.noalias() += x.template middleCols<3>(layout.accel_scale) * t.v_accel_scale.transpose();
  Cols a = x.template middleCols<3>(kGyroBias) * t.att_gyro_bias.transpose();
  if (layout.gyro_scale >= 0) a.noalias() += x.template middleCols<3>(layout.gyro_scale) * t.att_gyro_scale.transpose();
  x.template middleCols<3>(kPosition) += t.h * (x.template middleCols<3>(kVelocity) + 0.5 * w);
  x.template middleCols<3>(kVelocity) += w;
  x.template middleCols<3>(kAttitude) += a;
  if (t.gyro_bias_decay != 1.0) x.template middleCols<3>(kGyroBias) *= t.gyro_bias_decay;
  if (t.accel_bias_decay != 1.0) x.template middleCols<3>(kAccelBias) *= t.accel_bias_decay;
}

/// X ← Φ X by rows.
template <int N, typename Block>
void multiply_transition_rows(Block& x, const EskfTransition& t, const EskfLayout& layout) {
  using namespace eskf_index;
  using Rows = Eigen::Matrix<double, 3, N>;
  Rows w = t.v_att * x.template middleRows<3>(kAttitude) + t.v_accel_bias * x.template middleRows<3>(kAccelBias);
  if (layout.accel_scale >= 0) w.noalias() += t.v_accel_scale * x.template middleRows<3>(layout.accel_scale);
  Rows a = t.att_gyro_bias * x.template middleRows<3>(kGyroBias);
  if (layout.gyro_scale >= 0) a.noalias() += t.att_gyro_scale * x.template middleRows<3>(layout.gyro_scale);
  x.template middleRows<3>(kPosition) += t.h * (x.template middleRows<3>(kVelocity) + 0.5 * w);
  x.template middleRows<3>(kVelocity) += w;
  x.template middleRows<3>(kAttitude) += a;
  if (t.gyro_bias_decay != 1.0) x.template middleRows<3>(kGyroBias) *= t.gyro_bias_decay;
  if (t.accel_bias_decay != 1.0) x.template middleRows<3>(kAccelBias) *= t.accel_bias_decay;
}

void add_diagonal_block(EskfMatrix& p, int offset, int size, double value) {
  for (int i = 0; i < size; ++i) p(offset + i, offset + i) += value;
}

}  // namespace

void propagate_covariance(EskfMatrix& covariance, const EskfTransition& transition, const EskfProcessNoise& q,
                          const EskfLayout& layout) {
  with_dimension(layout.dimension, [&](auto dimension) {
    constexpr int N = decltype(dimension)::value;
    auto p = covariance.template topLeftCorner<N, N>();
    multiply_transition_columns<N>(p, transition, layout);
    multiply_transition_rows<N>(p, transition, layout);
  });
  using namespace eskf_index;
  add_diagonal_block(covariance, kPosition, 3, q.position);
  for (int i = 0; i < 3; ++i) {
    covariance(kPosition + i, kVelocity + i) += q.position_velocity;
    covariance(kVelocity + i, kPosition + i) += q.position_velocity;
  }
  add_diagonal_block(covariance, kVelocity, 3, q.velocity);
  add_diagonal_block(covariance, kAttitude, 3, q.attitude);
  add_diagonal_block(covariance, kGyroBias, 3, q.gyro_bias);
  add_diagonal_block(covariance, kAccelBias, 3, q.accel_bias);
  if (layout.gyro_scale >= 0) add_diagonal_block(covariance, layout.gyro_scale, 3, q.gyro_scale);
  if (layout.accel_scale >= 0) add_diagonal_block(covariance, layout.accel_scale, 3, q.accel_scale);
  if (layout.time_offset >= 0) covariance(layout.time_offset, layout.time_offset) += q.time_offset;
  if (layout.lever_arm >= 0) add_diagonal_block(covariance, layout.lever_arm, 3, q.lever_arm);
}

// The products below are written as lazyProduct: coefficient-based loops on fixed sizes (the inner
// dimension is 2, 3 or n ≤ 25), which is what Eigen would pick at run time anyway, without instantiating its
// blocked GEMM path for every size (that alone tripled this file's compile time).
template <int M>
double innovation_nis(const EskfMatrix& covariance, const EskfLinearMeasurement<M>& m, int dimension) {
  double nis = std::numeric_limits<double>::quiet_NaN();
  with_dimension(dimension, [&](auto d) {
    constexpr int N = decltype(d)::value;
    const Eigen::Matrix<double, M, N> h = m.jacobian.template leftCols<N>();
    const Eigen::Matrix<double, N, M> pht = covariance.template topLeftCorner<N, N>().lazyProduct(h.transpose());
    const Eigen::Matrix<double, M, M> s = h.lazyProduct(pht) + m.noise;
    const Eigen::LLT<Eigen::Matrix<double, M, M>> llt(s);
    if (llt.info() == Eigen::Success) nis = m.residual.dot(llt.solve(m.residual));
  });
  return nis;
}

template <int M>
EskfVector joseph_update(EskfMatrix& covariance, const EskfLinearMeasurement<M>& m, int dimension) {
  EskfVector error = EskfVector::Zero();
  with_dimension(dimension, [&](auto d) {
    constexpr int N = decltype(d)::value;
    using MatrixNM = Eigen::Matrix<double, N, M>;
    using MatrixNN = Eigen::Matrix<double, N, N>;
    auto p = covariance.template topLeftCorner<N, N>();
    const Eigen::Matrix<double, M, N> h = m.jacobian.template leftCols<N>();
    const MatrixNM pht = p.lazyProduct(h.transpose());
    const Eigen::Matrix<double, M, M> s = h.lazyProduct(pht) + m.noise;
    const Eigen::Matrix<double, M, M> s_inverse = s.inverse();
    const MatrixNM k = pht.lazyProduct(s_inverse);  // K = P Hᵀ S⁻¹
    error.template head<N>() = k.lazyProduct(m.residual);
    const MatrixNN a = p - k.lazyProduct(pht.transpose());  // (I − KH) P
    const MatrixNM aht = a.lazyProduct(h.transpose());
    const MatrixNM kr = k.lazyProduct(m.noise);
    const MatrixNN updated = a - aht.lazyProduct(k.transpose()) + kr.lazyProduct(k.transpose());
    p = 0.5 * (updated + updated.transpose());
  });
  return error;
}

template double innovation_nis<2>(const EskfMatrix&, const EskfLinearMeasurement<2>&, int);
template double innovation_nis<3>(const EskfMatrix&, const EskfLinearMeasurement<3>&, int);
template EskfVector joseph_update<2>(EskfMatrix&, const EskfLinearMeasurement<2>&, int);
template EskfVector joseph_update<3>(EskfMatrix&, const EskfLinearMeasurement<3>&, int);

void reset_after_injection(EskfMatrix& covariance, const Vec3& injected_attitude, int dimension) {
  const Mat3 g = Mat3::Identity() + 0.5 * skew(injected_attitude);
  with_dimension(dimension, [&](auto d) {
    constexpr int N = decltype(d)::value;
    auto p = covariance.template topLeftCorner<N, N>();
    const Eigen::Matrix<double, 3, N> rows = g * p.template middleRows<3>(eskf_index::kAttitude);
    p.template middleRows<3>(eskf_index::kAttitude) = rows;
    const Eigen::Matrix<double, N, 3> cols = p.template middleCols<3>(eskf_index::kAttitude) * g.transpose();
    p.template middleCols<3>(eskf_index::kAttitude) = cols;
  });
}

void symmetrize(EskfMatrix& covariance, int dimension) {
  with_dimension(dimension, [&](auto d) {
    constexpr int N = decltype(d)::value;
    auto p = covariance.template topLeftCorner<N, N>();
    p = 0.5 * (p + p.transpose()).eval();
  });
}

void copy_active_block(const EskfMatrix& from, EskfMatrix& to, int dimension) {
  with_dimension(dimension, [&](auto d) {
    constexpr int N = decltype(d)::value;
    to.template topLeftCorner<N, N>() = from.template topLeftCorner<N, N>();
  });
}

}  // namespace tiptrack::fusion
