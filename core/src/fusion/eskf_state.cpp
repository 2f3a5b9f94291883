#include "tiptrack/fusion/eskf_state.hpp"

namespace tiptrack::fusion {

EskfLayout EskfLayout::from(const EskfBlocks& blocks) {
  EskfLayout layout;
  int next = kEskfCoreStates;
  if (blocks.gyro_scale) { layout.gyro_scale = next; next += 3; }
  if (blocks.accel_scale) { layout.accel_scale = next; next += 3; }
  if (blocks.time_offset) { layout.time_offset = next; next += 1; }
  if (blocks.lever_arm) { layout.lever_arm = next; next += 3; }
  layout.dimension = next;
  return layout;
}

void inject_error(EskfNominal& nominal, const EskfVector& error, const EskfLayout& layout) {
  using namespace eskf_index;
  nominal.imu.position += error.segment<3>(kPosition);
  nominal.imu.velocity += error.segment<3>(kVelocity);
  nominal.imu.q_nb = (quat_from_rotvec(error.segment<3>(kAttitude)) * nominal.imu.q_nb).normalized();
  nominal.gyro_bias += error.segment<3>(kGyroBias);
  nominal.accel_bias += error.segment<3>(kAccelBias);
  if (layout.gyro_scale >= 0) nominal.gyro_scale += error.segment<3>(layout.gyro_scale);
  if (layout.accel_scale >= 0) nominal.accel_scale += error.segment<3>(layout.accel_scale);
  if (layout.time_offset >= 0) nominal.time_offset_s += error[layout.time_offset];
  if (layout.lever_arm >= 0) nominal.lever_arm_b += error.segment<3>(layout.lever_arm);
}

EskfVector error_between(const EskfNominal& a, const EskfNominal& b, const EskfLayout& layout) {
  using namespace eskf_index;
  EskfVector error = EskfVector::Zero();
  error.segment<3>(kPosition) = a.imu.position - b.imu.position;
  error.segment<3>(kVelocity) = a.imu.velocity - b.imu.velocity;
  // C_a = exp([φ×]) C_b  ⇒  φ = rotvec(q_a q_b⁻¹).
  error.segment<3>(kAttitude) = rotvec_from_quat(a.imu.q_nb * b.imu.q_nb.conjugate());
  error.segment<3>(kGyroBias) = a.gyro_bias - b.gyro_bias;
  error.segment<3>(kAccelBias) = a.accel_bias - b.accel_bias;
  if (layout.gyro_scale >= 0) error.segment<3>(layout.gyro_scale) = a.gyro_scale - b.gyro_scale;
  if (layout.accel_scale >= 0) error.segment<3>(layout.accel_scale) = a.accel_scale - b.accel_scale;
  if (layout.time_offset >= 0) error[layout.time_offset] = a.time_offset_s - b.time_offset_s;
  if (layout.lever_arm >= 0) error.segment<3>(layout.lever_arm) = a.lever_arm_b - b.lever_arm_b;
  return error;
}

Eigen::Matrix<double, 3, kEskfMaxStates> tip_position_jacobian(const EskfNominal& nominal, const EskfLayout& layout) {
  Eigen::Matrix<double, 3, kEskfMaxStates> jacobian = Eigen::Matrix<double, 3, kEskfMaxStates>::Zero();
  const Mat3 c = nominal.imu.q_nb.toRotationMatrix();
  jacobian.block<3, 3>(0, eskf_index::kPosition).setIdentity();
  jacobian.block<3, 3>(0, eskf_index::kAttitude) = -skew(c * nominal.lever_arm_b);
  if (layout.lever_arm >= 0) jacobian.block<3, 3>(0, layout.lever_arm) = c;
  return jacobian;
}

}  // namespace tiptrack::fusion
