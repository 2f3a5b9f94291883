#include "tiptrack/vision/rig_layout.hpp"

#include <cmath>
#include <stdexcept>

namespace tiptrack {

Eigen::Isometry3d look_along(const Vec3& centre_world, const Vec3& forward, const Vec3& up) {
  const Vec3 z = forward.normalized();
  const Vec3 x_raw = z.cross(up);
  if (x_raw.norm() < 1e-9) throw std::invalid_argument("look_along: forward is parallel to up");
  const Vec3 x = x_raw.normalized();
  const Vec3 y = z.cross(x);  // image y: downwards when up is up
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear().col(0) = x;
  t.linear().col(1) = y;
  t.linear().col(2) = z;
  t.translation() = centre_world;
  return t;
}

namespace {

void validate(const ArcLayoutOptions& o) {
  if (o.count < 1) throw std::invalid_argument("layout: count must be at least 1");
  if (!(o.radius > 0.0)) throw std::invalid_argument("layout: radius must be positive");
  if (!(o.spacing > 0.0) || o.spacing * (o.count - 1) >= 2.0 * M_PI + 1e-12) {
    throw std::invalid_argument("layout: spacing must be positive and the arc at most a full circle");
  }
}

double tilt_of(const ArcLayoutOptions& o) { return o.tilt < 0.0 ? std::atan2(o.height, o.radius) : o.tilt; }

Vec3 forward_of(double azimuth_towards_centre, double tilt) {
  return Vec3(std::cos(tilt) * std::cos(azimuth_towards_centre), std::cos(tilt) * std::sin(azimuth_towards_centre),
              -std::sin(tilt));
}

}  // namespace

CameraRig make_arc_rig(const ArcLayoutOptions& o) {
  validate(o);
  const double tilt = tilt_of(o);
  std::vector<RigCamera> cameras;
  cameras.reserve(static_cast<std::size_t>(o.count));
  for (int i = 0; i < o.count; ++i) {
    const double azimuth = o.heading + (i - 0.5 * (o.count - 1)) * o.spacing;
    const Vec3 centre = o.centre + Vec3(o.radius * std::cos(azimuth), o.radius * std::sin(azimuth), o.height);
    RigCamera camera{"cam" + std::to_string(i + 1), CameraModel(o.intrinsics),
                     look_along(centre, forward_of(azimuth + M_PI, tilt))};
    cameras.push_back(std::move(camera));
  }
  return CameraRig(std::move(cameras), o.T_nav_world);
}

CameraRig make_line_rig(const ArcLayoutOptions& o, double baseline) {
  validate(o);
  const double tilt = tilt_of(o);
  const Vec3 outward(std::cos(o.heading), std::sin(o.heading), 0.0);
  const Vec3 along(-std::sin(o.heading), std::cos(o.heading), 0.0);
  std::vector<RigCamera> cameras;
  for (int i = 0; i < o.count; ++i) {
    const Vec3 centre =
        o.centre + o.radius * outward + (i - 0.5 * (o.count - 1)) * baseline * along + Vec3(0.0, 0.0, o.height);
    RigCamera camera{"cam" + std::to_string(i + 1), CameraModel(o.intrinsics),
                     look_along(centre, forward_of(o.heading + M_PI, tilt))};
    cameras.push_back(std::move(camera));
  }
  return CameraRig(std::move(cameras), o.T_nav_world);
}

double arc_baseline(double radius, double spacing) { return 2.0 * radius * std::sin(0.5 * spacing); }

CameraIntrinsics intrinsics_from_fov(double horizontal_fov, int width, int height) {
  if (!(horizontal_fov > 0.0 && horizontal_fov < M_PI)) {
    throw std::invalid_argument("field of view must lie in (0, π)");
  }
  CameraIntrinsics c;
  c.width = width;
  c.height = height;
  c.fx = c.fy = 0.5 * width / std::tan(0.5 * horizontal_fov);
  c.cx = 0.5 * (width - 1);
  c.cy = 0.5 * (height - 1);
  return c;
}

double radius_for_workspace(double workspace_width, double horizontal_fov, double height) {
  const double slant = 0.5 * workspace_width / std::tan(0.5 * horizontal_fov);
  if (slant <= std::abs(height)) {
    throw std::invalid_argument("radius_for_workspace: the cameras are too high to span only that width");
  }
  return std::sqrt(slant * slant - height * height);
}

}  // namespace tiptrack
