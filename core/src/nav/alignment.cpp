#include "tiptrack/nav/alignment.hpp"

#include "tiptrack/common/rotation.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace tiptrack::nav {

void roll_pitch_from_specific_force(const Vec3& f, double& roll_rad, double& pitch_rad) {
  roll_rad = std::atan2(-f.y(), -f.z());
  pitch_rad = std::atan2(f.x(), std::hypot(f.y(), f.z()));
}

AlignmentResult align_from_means(const Vec3& mean_specific_force_b, const Vec3& mean_angular_rate_b,
                                 std::int64_t t_ns, const HolderReference& holder,
                                 const AlignmentOptions& options) {
  AlignmentResult result;
  result.mean_specific_force_b = mean_specific_force_b;
  result.mean_angular_rate_b = mean_angular_rate_b;
  result.gravity_mismatch = (mean_specific_force_b.norm() - options.gravity) / options.gravity;
  if (!(std::abs(result.gravity_mismatch) <= options.max_gravity_mismatch)) {
    std::ostringstream message;
    message << "alignment: mean specific force " << mean_specific_force_b.norm() << " m/s^2 differs from g = "
            << options.gravity << " m/s^2 by more than " << 100.0 * options.max_gravity_mismatch
            << "% (tool not static in the holder, or accelerometer units wrong)";
    throw std::invalid_argument(message.str());
  }
  roll_pitch_from_specific_force(mean_specific_force_b, result.roll_rad, result.pitch_rad);
  result.yaw_rad = holder.heading_rad;
  result.state.t_ns = t_ns;
  result.state.q_nb = quat_from_euler(result.roll_rad, result.pitch_rad, result.yaw_rad);
  result.state.velocity.setZero();
  result.state.position = imu_position_from_tip(holder.tip_position_n, result.state.q_nb, options.lever_arm_b);
  return result;
}

AlignmentResult align_in_holder(const ImuIncrement* increments, std::size_t count,
                                const HolderReference& holder, const AlignmentOptions& options) {
  if (increments == nullptr || count == 0) throw std::invalid_argument("alignment: empty static window");
  Vec3 sum_dv = Vec3::Zero(), sum_dtheta = Vec3::Zero();
  double duration = 0.0;
  for (std::size_t i = 0; i < count; ++i) {
    sum_dv += increments[i].delta_velocity;
    sum_dtheta += increments[i].delta_theta;
    duration += increments[i].dt;
  }
  if (!(duration > 0.0)) throw std::invalid_argument("alignment: static window has no duration");
  return align_from_means(sum_dv / duration, sum_dtheta / duration, increments[count - 1].t_ns, holder, options);
}

}  // namespace tiptrack::nav
