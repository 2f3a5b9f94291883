#pragma once
// Layout generator: cameras on an arc or a full circle around a workspace centre (thesis §3.1.1, eq. 3.1),
// or on a straight line (thesis Fig. 28, the configuration the arc is compared with).
//
// Layout world frame: z up, the workspace centre at `centre`. Camera i sits at azimuth
//   ψ_i = heading + (i − (N−1)/2)·spacing
// at horizontal distance `radius` from the centre and `height` above it, looking back towards the centre's
// vertical axis, its optical axis depressed by `tilt` below the horizontal (tilt = atan(height/radius) aims
// at the centre itself). Image x is horizontal (no roll), image y points downwards.
//
// Thesis eq. 3.1: with spacing π/4 (four cameras on a semicircle, the half of an octagon) the distance between
// adjacent cameras is d = 2 r tan(π/8), r the inradius of the octagon whose vertices hold the cameras. Here the
// cameras are on a circle of radius R = r / cos(π/8), so the chord is 2 R sin(π/8) = 2 r tan(π/8): the same
// baseline. The semicircle of 4 uses spacing π/4, the circles of 8 and 12 spacing 2π/8 and 2π/12.
#include "tiptrack/vision/camera_rig.hpp"

namespace tiptrack {

struct ArcLayoutOptions {
  int count = 4;
  double spacing = M_PI / 4.0;  ///< azimuth between adjacent cameras, rad (2π/count: full circle)
  double heading = 0.0;         ///< azimuth of the middle of the arc, rad (from +x towards +y)
  double radius = 0.8;          ///< horizontal distance camera centre → workspace axis, m
  double height = 0.6;          ///< camera centre above the workspace centre, m
  double tilt = -1.0;           ///< depression of the optical axis below horizontal, rad; < 0: aim at centre
  Vec3 centre = Vec3::Zero();
  CameraIntrinsics intrinsics;  ///< the same for every camera
  Eigen::Isometry3d T_nav_world = Eigen::Isometry3d::Identity();
};

/// Four cameras on a semicircle (spacing π/4), eight or twelve on a full circle, or any arc.
CameraRig make_arc_rig(const ArcLayoutOptions& options);

/// `count` cameras on a straight line, perpendicular to the heading direction, at horizontal distance `radius`
/// from the centre, spaced by `baseline`, all with the same (parallel) optical axis looking towards the
/// centre (thesis Fig. 28). Uses count, heading, radius, height, tilt, centre, intrinsics of `options`.
CameraRig make_line_rig(const ArcLayoutOptions& options, double baseline);

/// Baseline between adjacent cameras of an arc: the chord 2 R sin(spacing/2) (= 2 r tan(π/8), eq. 3.1).
double arc_baseline(double radius, double spacing);

/// Intrinsics of a distortion-free camera whose horizontal field of view is `horizontal_fov` (rad) on a
/// width × height image with square pixels and the principal point at the image centre.
CameraIntrinsics intrinsics_from_fov(double horizontal_fov, int width, int height);

/// Horizontal radius at which a camera `height` above the centre, aiming at it, spans `workspace_width`
/// across its horizontal field of view `horizontal_fov` at the centre: slant range D = (w/2)/tan(fov/2),
/// radius = sqrt(D² − h²). Throws if the camera is already too high for that width.
double radius_for_workspace(double workspace_width, double horizontal_fov, double height);

/// Pose of a camera at `centre_world` looking along `forward` (world), image x horizontal w.r.t. `up`.
Eigen::Isometry3d look_along(const Vec3& centre_world, const Vec3& forward, const Vec3& up = Vec3::UnitZ());

}  // namespace tiptrack
