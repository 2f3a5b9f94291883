#pragma once
// Small scenes shared by the renderer and detector tests: a 128×96 camera whose pixel scale matches the thesis
// cameras (f ≈ 220 px, the 4 mm tip ≈ 1.1 px radius at 0.8 m), and a plain intensity centroid.
#include "tiptrack/vision/render_frame.hpp"
#include "tiptrack/vision/render_tool_motion.hpp"

#include <opencv2/core.hpp>

namespace tiptrack::vision::testing {

inline CameraIntrinsics small_intrinsics(bool distorted = false) {
  CameraIntrinsics k;
  k.fx = 220.0;
  k.fy = 220.0;
  k.cx = 63.5;
  k.cy = 47.5;
  k.width = 128;
  k.height = 96;
  if (distorted) {  // the thesis' lens (Table 3, camera 1)
    k.k1 = -0.3494;
    k.k2 = 0.1511;
    k.p1 = 0.0032;
    k.p2 = -0.0030;
  }
  return k;
}

inline Eigen::Isometry3d translation(double x, double y, double z) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.translation() = Vec3(x, y, z);
  return t;
}

/// The default pen reduced to its tip, moving with a constant twist from `start` at t = 0.
inline RenderScene tip_scene(const Eigen::Isometry3d& start, const Vec3& velocity = Vec3::Zero()) {
  RenderScene scene;
  scene.tool = ToolModel::ir_pen();
  scene.tool.markers.resize(1);
  scene.T_world_tool = constant_twist_motion(start, 0.0, velocity, Vec3::Zero());
  return scene;
}

/// Background-subtracted intensity centroid over the pixels within `radius` of `centre`; rows of one parity
/// only if parity is 0 or 1.
inline Vec2 intensity_centroid(const cv::Mat& image, const Vec2& centre, double radius, double background,
                               int parity = -1) {
  double f = 0, x = 0, y = 0;
  for (int v = 0; v < image.rows; ++v) {
    if (parity >= 0 && (v & 1) != parity) continue;
    for (int u = 0; u < image.cols; ++u) {
      if ((Vec2(u, v) - centre).norm() > radius) continue;
      const double w = image.at<unsigned char>(v, u) - background;
      f += w;
      x += w * u;
      y += w * v;
    }
  }
  return Vec2(x / f, y / f);
}

}  // namespace tiptrack::vision::testing
