#include "tiptrack/vision/camera_rig.hpp"

#include <stdexcept>

namespace tiptrack {

CameraRig::CameraRig(std::vector<RigCamera> cameras, const Eigen::Isometry3d& T_nav_world)
    : cameras_(std::move(cameras)), T_nav_world_(T_nav_world) {
  for (const RigCamera& camera : cameras_) {
    const Mat3 r = camera.T_world_cam.linear();
    if (!(r.transpose() * r).isIdentity(1e-9) || r.determinant() < 0.0) {
      throw std::invalid_argument("camera '" + camera.name + "': T_world_cam rotation is not a proper rotation");
    }
  }
}

Vec2 CameraRig::project(std::size_t index, const Vec3& point_world) const {
  const RigCamera& c = cameras_.at(index);
  return c.model.project(point_world, c.T_world_cam);
}

bool CameraRig::sees(std::size_t index, const Vec3& point_world, const VisibilityOptions& options,
                     Vec2* pixel) const {
  const RigCamera& c = cameras_.at(index);
  const Vec3 p = c.T_world_cam.linear().transpose() * (point_world - c.T_world_cam.translation());
  if (!(p.z() >= options.min_depth) || !(p.z() <= options.max_depth)) return false;
  const double r2 = (p.x() * p.x() + p.y() * p.y()) / (p.z() * p.z());
  if (r2 > c.model.monotonic_radius_sq()) return false;  // would fold back into the image: not seen
  const Vec2 uv = c.model.project(p);
  if (!c.model.in_image(uv, options.margin_px)) return false;
  if (pixel) *pixel = uv;
  return true;
}

int CameraRig::count_seeing(const Vec3& point_world, const VisibilityOptions& options) const {
  int count = 0;
  for (std::size_t i = 0; i < cameras_.size(); ++i) count += sees(i, point_world, options) ? 1 : 0;
  return count;
}

}  // namespace tiptrack
