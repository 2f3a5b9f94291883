#pragma once
// A multi-camera rig: N cameras, each with intrinsics and a pose, plus the registration of the vision world
// frame to the SDINS navigation frame (thesis §3.1.5).
//
// Conventions:
//   T_world_cam maps camera coordinates to world coordinates: P_w = T_world_cam · P_c. Its translation is the
//   camera centre in the world frame; its rotation's columns are the camera axes (x right, y down, z along the
//   optical axis) expressed in the world frame. OpenCV's rvec/tvec (and the thesis' Table 4) give the inverse,
//   T_cam_world: P_c = R·P_w + t.
//   T_nav_world maps world coordinates to the navigation frame (NED): P_n = T_nav_world · P_w.
// Lengths in metres.
#include "tiptrack/vision/camera_model.hpp"

#include <Eigen/Geometry>
#include <string>
#include <vector>

namespace tiptrack {

struct RigCamera {
  std::string name;
  CameraModel model;
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();

  Vec3 centre() const { return T_world_cam.translation(); }
  Vec3 optical_axis() const { return T_world_cam.linear().col(2); }
  Vec3 to_camera(const Vec3& point_world) const { return T_world_cam.inverse(Eigen::Isometry) * point_world; }
};

/// Visibility criteria: the point is in front of the camera, its depth (Z in the camera frame) within
/// [min_depth, max_depth] metres, inside the monotonic region of the distortion, and its pixel at least
/// margin_px inside the image.
struct VisibilityOptions {
  double min_depth = 0.05;
  double max_depth = 1e9;
  double margin_px = 0.0;
};

class CameraRig {
 public:
  CameraRig() = default;
  CameraRig(std::vector<RigCamera> cameras, const Eigen::Isometry3d& T_nav_world);

  std::size_t size() const { return cameras_.size(); }
  const RigCamera& camera(std::size_t index) const { return cameras_.at(index); }
  const std::vector<RigCamera>& cameras() const { return cameras_; }
  const Eigen::Isometry3d& T_nav_world() const { return T_nav_world_; }
  void set_T_nav_world(const Eigen::Isometry3d& T_nav_world) { T_nav_world_ = T_nav_world; }

  /// Pixel of a world point in camera `index` (no visibility check).
  Vec2 project(std::size_t index, const Vec3& point_world) const;
  /// True if camera `index` sees the world point under `options`; writes the pixel if seen.
  bool sees(std::size_t index, const Vec3& point_world, const VisibilityOptions& options,
            Vec2* pixel = nullptr) const;
  /// Number of cameras that see the point.
  int count_seeing(const Vec3& point_world, const VisibilityOptions& options) const;

 private:
  std::vector<RigCamera> cameras_;
  Eigen::Isometry3d T_nav_world_ = Eigen::Isometry3d::Identity();
};

}  // namespace tiptrack
