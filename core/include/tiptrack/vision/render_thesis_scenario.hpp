#pragma once
// The detection scenario (tip error and detection time per frame), shared by the GoogleTest and tools/bench: the
// thesis rig (thesis_rig.hpp) watching the default pen (ToolModel::ir_pen) carried by a core/sim trajectory (default
// hand-3d: ±10 cm per axis and ±30° per Euler angle, 0.1–2 Hz, with tremor) whose tip path is centred on the
// rig's workspace centre, at the thesis frame grabber's 20 frames/s, with the renderer's default exposure
// (1/60 s, 16 sub-frames of motion blur), defocus and noise, on a flat 20 DN background.
// Frame k is rendered at t_k = start_s + k / frame_rate_hz; the truth is the projection at t_k, the middle of
// the exposure.
#include "tiptrack/sim/trajectory.hpp"
#include "tiptrack/vision/camera_rig.hpp"
#include "tiptrack/vision/render_frame.hpp"
#include "tiptrack/vision/render_scene.hpp"

#include <memory>
#include <string>

namespace tiptrack::vision {

struct DetectionScenarioOptions {
  std::string trajectory = "hand-3d";
  std::uint64_t seed = 1;          ///< trajectory draw and render noise
  double frame_rate_hz = 20.0;     ///< thesis §3.3: the frame grabber captures 4 cameras at 20 frames/s
  double start_s = 0.0;
  RenderOptions render;            ///< render.seed is overwritten by seed
  /// Throws std::invalid_argument naming the bad field.
  void validate() const;
};

struct DetectionScenario {
  CameraRig rig;
  RenderScene scene;
  std::shared_ptr<const sim::Trajectory> trajectory;
  RenderOptions render;
  double start_s = 0.0;
  double frame_period_s = 0.05;

  double frame_time(std::size_t frame) const { return start_s + static_cast<double>(frame) * frame_period_s; }
  /// Speed of the tip at t, m/s (exact, from the trajectory).
  double tip_speed(double t_s) const;
};

DetectionScenario make_thesis_detection_scenario(const DetectionScenarioOptions& options = {});

}  // namespace tiptrack::vision
