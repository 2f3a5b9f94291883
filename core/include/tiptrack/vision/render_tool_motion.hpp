#pragma once
// Tool motions for the synthetic renderer (RenderScene::T_world_tool): a constant twist, and a core/sim
// trajectory placed in the rig's world frame.
//
// Constant twist: T_world_tool(t) = [Exp(ω·(t − t0))·R0, p0 + v·(t − t0)], i.e. the tool origin (the tip)
// moves at the constant world velocity v and the tool turns about the tip at the constant world angular
// velocity ω. For a sphere at the tip seen by a distortion-free camera with v parallel to the image plane this
// gives a constant image velocity, the case in which the blurred blob's centroid equals the mid-exposure image.
//
// Trajectory: core/sim trajectories give the tip's kinematics in the NED navigation frame, with body z along
// the tool axis towards the tip (sim/trajectory.hpp). The renderer's tool frame has its origin at the tip and
// +z along the shaft towards the hand, so R_nav_tool = R_nb·diag(1, −1, −1) (a half turn about body x), and
//   T_world_tool(t) = T_world_nav · [R_nav_tool(t), p_tip_nav(t)],   T_world_nav = rig.T_nav_world()⁻¹.
// The returned function shares ownership of the trajectory and is safe to call from several threads (the
// trajectories are immutable).
#include "tiptrack/sim/trajectory.hpp"
#include "tiptrack/vision/render_scene.hpp"

#include <memory>

namespace tiptrack::vision {

ToolPoseAtTime constant_twist_motion(const Eigen::Isometry3d& T_world_tool_at_t0, double t0_s,
                                     const Vec3& velocity_world, const Vec3& angular_velocity_world);

/// Rotation from the simulator's body axes to the renderer's tool axes: diag(1, −1, −1).
Mat3 R_body_tool();

ToolPoseAtTime trajectory_motion(std::shared_ptr<const sim::Trajectory> trajectory, const Eigen::Isometry3d& T_world_nav);

}  // namespace tiptrack::vision
