// The linearised ESKF model; derivations in eskf_model.hpp.
#include "tiptrack/fusion/eskf_model.hpp"

#include "tiptrack/common/rotation.hpp"

#include <cmath>

namespace tiptrack::fusion {

namespace {

Mat3 inverse_gain(const Vec3& scale) {
  return Vec3(1.0 / (1.0 + scale.x()), 1.0 / (1.0 + scale.y()), 1.0 / (1.0 + scale.z())).asDiagonal();
}

double decay(const EskfNoise& noise, double correlation_time_s, double h) {
  return (noise.bias_model == BiasModel::kGaussMarkov && correlation_time_s > 0.0) ? std::exp(-h / correlation_time_s)
                                                                                    : 1.0;
}

}  // namespace

EskfTransition eskf_transition(const nav::StrapdownStep& step, const EskfNominal& nominal, const EskfNoise& noise) {
  EskfTransition t;
  const double h = step.dt;
  t.h = h;
  const Mat3 c_mean = 0.5 * (step.c_previous + step.c_current);
  const Mat3 c_da = c_mean * inverse_gain(nominal.accel_scale);
  const Mat3 c_dg = c_mean * inverse_gain(nominal.gyro_scale);
  const Vec3 dv_n = c_mean * step.delta_velocity;
  t.v_att = -skew(dv_n);
  t.v_accel_bias = -c_da * h;
  t.v_accel_scale = -c_da * step.delta_velocity.asDiagonal();
  t.att_gyro_bias = -c_dg * h;
  t.att_gyro_scale = -c_dg * step.delta_theta.asDiagonal();
  t.gyro_bias_decay = decay(noise, noise.gyro_bias_correlation_time_s, h);
  t.accel_bias_decay = decay(noise, noise.accel_bias_correlation_time_s, h);
  return t;
}

EskfProcessNoise eskf_process_noise(double h, const EskfNoise& noise) {
  EskfProcessNoise q;
  const double qa = noise.accel_white * noise.accel_white;
  q.velocity = qa * h;
  q.position_velocity = qa * h * h / 2.0;
  q.position = qa * h * h * h / 3.0;
  q.attitude = noise.gyro_white * noise.gyro_white * h;
  q.gyro_bias = noise.gyro_bias_drift * noise.gyro_bias_drift * h;
  q.accel_bias = noise.accel_bias_drift * noise.accel_bias_drift * h;
  q.gyro_scale = noise.gyro_scale_drift * noise.gyro_scale_drift * h;
  q.accel_scale = noise.accel_scale_drift * noise.accel_scale_drift * h;
  q.time_offset = noise.time_offset_drift * noise.time_offset_drift * h;
  q.lever_arm = noise.lever_arm_drift * noise.lever_arm_drift * h;
  return q;
}

EskfMatrix dense_transition(const EskfTransition& t, const EskfLayout& layout) {
  using namespace eskf_index;
  EskfMatrix phi = EskfMatrix::Identity();
  phi.block<3, 3>(kPosition, kVelocity) = t.h * Mat3::Identity();
  phi.block<3, 3>(kPosition, kAttitude) = 0.5 * t.h * t.v_att;
  phi.block<3, 3>(kPosition, kAccelBias) = 0.5 * t.h * t.v_accel_bias;
  phi.block<3, 3>(kVelocity, kAttitude) = t.v_att;
  phi.block<3, 3>(kVelocity, kAccelBias) = t.v_accel_bias;
  phi.block<3, 3>(kAttitude, kGyroBias) = t.att_gyro_bias;
  phi.block<3, 3>(kGyroBias, kGyroBias) *= t.gyro_bias_decay;
  phi.block<3, 3>(kAccelBias, kAccelBias) *= t.accel_bias_decay;
  if (layout.accel_scale >= 0) {
    phi.block<3, 3>(kPosition, layout.accel_scale) = 0.5 * t.h * t.v_accel_scale;
    phi.block<3, 3>(kVelocity, layout.accel_scale) = t.v_accel_scale;
  }
  if (layout.gyro_scale >= 0) phi.block<3, 3>(kAttitude, layout.gyro_scale) = t.att_gyro_scale;
  return phi;
}

EskfMatrix dense_process_noise(const EskfProcessNoise& q, const EskfLayout& layout) {
  using namespace eskf_index;
  EskfMatrix m = EskfMatrix::Zero();
  const Mat3 i = Mat3::Identity();
  m.block<3, 3>(kPosition, kPosition) = q.position * i;
  m.block<3, 3>(kPosition, kVelocity) = q.position_velocity * i;
  m.block<3, 3>(kVelocity, kPosition) = q.position_velocity * i;
  m.block<3, 3>(kVelocity, kVelocity) = q.velocity * i;
  m.block<3, 3>(kAttitude, kAttitude) = q.attitude * i;
  m.block<3, 3>(kGyroBias, kGyroBias) = q.gyro_bias * i;
  m.block<3, 3>(kAccelBias, kAccelBias) = q.accel_bias * i;
  if (layout.gyro_scale >= 0) m.block<3, 3>(layout.gyro_scale, layout.gyro_scale) = q.gyro_scale * i;
  if (layout.accel_scale >= 0) m.block<3, 3>(layout.accel_scale, layout.accel_scale) = q.accel_scale * i;
  if (layout.time_offset >= 0) m(layout.time_offset, layout.time_offset) = q.time_offset;
  if (layout.lever_arm >= 0) m.block<3, 3>(layout.lever_arm, layout.lever_arm) = q.lever_arm * i;
  return m;
}

EskfLinearMeasurement<3> tip_position_measurement(const EskfNominal& nominal, const EskfLayout& layout,
                                                  const Vec3& measured, const Mat3& covariance, double delta_s) {
  using namespace eskf_index;
  EskfLinearMeasurement<3> m;
  const Mat3 c = nominal.imu.q_nb.toRotationMatrix();
  const Vec3& r = nominal.lever_arm_b;
  const Vec3& omega = nominal.omega_b;
  const Vec3 lever_n = c * r;
  const Vec3 lever_velocity_n = c * omega.cross(r);
  const Vec3 tip_velocity = nominal.imu.velocity + lever_velocity_n;
  const Vec3 predicted = nominal.imu.position + lever_n + delta_s * tip_velocity +
                         0.5 * delta_s * delta_s * nominal.tip_acceleration_n;
  m.residual = measured - predicted;
  m.noise = covariance;
  auto& H = m.jacobian;
  H.block<3, 3>(0, kPosition).setIdentity();
  H.block<3, 3>(0, kVelocity) = delta_s * Mat3::Identity();
  H.block<3, 3>(0, kAttitude) = -skew(lever_n + delta_s * lever_velocity_n);
  if (delta_s != 0.0) {
    const Mat3 bias_block = delta_s * c * skew(r) * inverse_gain(nominal.gyro_scale);
    H.block<3, 3>(0, kGyroBias) = bias_block;
    if (layout.gyro_scale >= 0) H.block<3, 3>(0, layout.gyro_scale) = bias_block * omega.asDiagonal();
  }
  if (layout.time_offset >= 0) H.col(layout.time_offset) = tip_velocity + delta_s * nominal.tip_acceleration_n;
  if (layout.lever_arm >= 0) H.block<3, 3>(0, layout.lever_arm) = c * (Mat3::Identity() + delta_s * skew(omega));
  return m;
}

EskfLinearMeasurement<2> shaft_direction_measurement(const EskfNominal& nominal, const EskfLayout& layout,
                                                     const Vec3& shaft_axis_b, const Vec3& measured_direction,
                                                     const Mat3& covariance, double delta_s) {
  using namespace eskf_index;
  EskfLinearMeasurement<2> m;
  const Mat3 c = nominal.imu.q_nb.toRotationMatrix();
  const Vec3 u = shaft_axis_b.normalized();
  const Vec3 unnormalized = c * (u + delta_s * nominal.omega_b.cross(u));
  const double norm = unnormalized.norm();
  const Vec3 predicted = unnormalized / norm;
  // Orthonormal tangent basis B = [e1 e2] ⊥ ẑ.
  const Vec3 helper = std::abs(predicted.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
  const Vec3 e1 = predicted.cross(helper).normalized();
  const Vec3 e2 = predicted.cross(e1);
  Eigen::Matrix<double, 2, 3> basis_t;
  basis_t.row(0) = e1.transpose();
  basis_t.row(1) = e2.transpose();
  m.residual = basis_t * (measured_direction.normalized() - predicted);
  m.noise = basis_t * covariance * basis_t.transpose();
  Eigen::Matrix<double, 3, kEskfMaxStates> h3 = Eigen::Matrix<double, 3, kEskfMaxStates>::Zero();
  h3.block<3, 3>(0, kAttitude) = -skew(predicted);
  if (delta_s != 0.0) {
    const Mat3 bias_block = delta_s / norm * c * skew(u) * inverse_gain(nominal.gyro_scale);
    h3.block<3, 3>(0, kGyroBias) = bias_block;
    if (layout.gyro_scale >= 0) h3.block<3, 3>(0, layout.gyro_scale) = bias_block * nominal.omega_b.asDiagonal();
  }
  // (The tangential part of a change of the unnormalised prediction v is Bᵀ δv / |v|.)
  if (layout.time_offset >= 0) h3.col(layout.time_offset) = c * nominal.omega_b.cross(u) / norm;
  m.jacobian = basis_t * h3;
  return m;
}

}  // namespace tiptrack::fusion
