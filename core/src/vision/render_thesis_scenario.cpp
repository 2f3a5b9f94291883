// The thesis detection scenario (render_thesis_scenario.hpp).
#include "tiptrack/vision/render_thesis_scenario.hpp"

#include "tiptrack/vision/render_tool_motion.hpp"
#include "tiptrack/vision/thesis_rig.hpp"

#include <stdexcept>

namespace tiptrack::vision {

void DetectionScenarioOptions::validate() const {
  if (!(frame_rate_hz > 0)) throw std::invalid_argument("scenario frame_rate_hz must be > 0");
  if (!std::isfinite(start_s)) throw std::invalid_argument("scenario start_s must be finite");
  render.validate();
}

double DetectionScenario::tip_speed(double t_s) const { return trajectory->tip_state(t_s).velocity.norm(); }

DetectionScenario make_thesis_detection_scenario(const DetectionScenarioOptions& options) {
  options.validate();
  DetectionScenario s;
  s.rig = thesis_rig();
  sim::TrajectoryOptions trajectory;
  trajectory.seed = options.seed;
  trajectory.origin_n = s.rig.T_nav_world() * thesis_workspace_centre();
  s.trajectory = sim::make_trajectory(options.trajectory, trajectory);
  s.scene.background_dn = 20.0;
  s.scene.tool = ToolModel::ir_pen();
  s.scene.T_world_tool = trajectory_motion(s.trajectory, s.rig.T_nav_world().inverse(Eigen::Isometry));
  s.render = options.render;
  s.render.seed = options.seed;
  s.start_s = options.start_s;
  s.frame_period_s = 1.0 / options.frame_rate_hz;
  return s;
}

}  // namespace tiptrack::vision
