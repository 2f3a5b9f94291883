// Tool motions for the renderer (render_tool_motion.hpp).
#include "tiptrack/vision/render_tool_motion.hpp"

#include "tiptrack/common/rotation.hpp"

#include <stdexcept>

namespace tiptrack::vision {

ToolPoseAtTime constant_twist_motion(const Eigen::Isometry3d& T_world_tool_at_t0, double t0_s,
                                     const Vec3& velocity_world, const Vec3& angular_velocity_world) {
  if (!velocity_world.allFinite()) throw std::invalid_argument("tool velocity must be finite");
  if (!angular_velocity_world.allFinite()) throw std::invalid_argument("tool angular_velocity must be finite");
  const Mat3 R0 = T_world_tool_at_t0.linear();
  const Vec3 p0 = T_world_tool_at_t0.translation();
  return [R0, p0, t0_s, velocity_world, angular_velocity_world](double t) {
    const double dt = t - t0_s;
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = quat_from_rotvec(angular_velocity_world * dt).toRotationMatrix() * R0;
    T.translation() = p0 + velocity_world * dt;
    return T;
  };
}

Mat3 R_body_tool() { return Eigen::Vector3d(1.0, -1.0, -1.0).asDiagonal(); }

ToolPoseAtTime trajectory_motion(std::shared_ptr<const sim::Trajectory> trajectory, const Eigen::Isometry3d& T_world_nav) {
  if (!trajectory) throw std::invalid_argument("trajectory must not be empty");
  const Mat3 R_bt = R_body_tool();
  return [trajectory = std::move(trajectory), T_world_nav, R_bt](double t) {
    const KinematicState s = trajectory->tip_state(t);
    Eigen::Isometry3d T_nav_tool = Eigen::Isometry3d::Identity();
    T_nav_tool.linear() = s.q_nb.toRotationMatrix() * R_bt;
    T_nav_tool.translation() = s.position;
    return Eigen::Isometry3d(T_world_nav * T_nav_tool);
  };
}

}  // namespace tiptrack::vision
