#pragma once
// Triangulation of one point (the tool tip) from its pixels in the cameras of a rig.
//
//  (a) The thesis method (§3.3.5, Table 6): triangulate each pair of adjacent cameras (i, i+1) - as the MATLAB
//      toolbox's stereo_triangulation does, the midpoint of the common perpendicular of the two rays - and
//      average the pairs. Pairs with a camera that did not see the point are skipped. It has no defence
//      against one bad camera: a wrong pixel drags every pair it belongs to.
//  (b) TipTrack's N-view method: a linear DLT on all observations (world coordinates centred and scaled on the
//      camera centres for conditioning; each camera contributes the rows x'·P3 − P1, y'·P3 − P2 in undistorted
//      normalised coordinates, weighted by 1/σ), then Gauss–Newton on the pixel reprojection error
//          min_X Σ_i |π_i(X) − u_i|² / σ_i²,
//      with the analytic 2x3 Jacobians of CameraModel::project. Its covariance is the inverse Gauss–Newton
//      normal matrix, (Σ J_iᵀ J_i / σ_i²)⁻¹ (m²), valid for the pixel noise σ_i given with each observation.
//  (c) Robust consensus over camera pairs: every pair of observing cameras (all of them, the exhaustive and
//      deterministic form of RANSAC over pairs: at most 120 pairs for 16 cameras) is triangulated; its support
//      is the set of cameras that reproject within `inlier_threshold_px`; the largest support wins, ties
//      broken by the smaller sum of squared reprojection errors of the support. (b) is then run on the
//      support, and the support is re-evaluated against the refined point (up to three times).
//
// Residuals are reported per rig camera: reprojection (px) and ray residual, the distance from the point to
// the camera's back-projected ray (m; ×1000 for mm). No heap allocation: at most kMaxTriangulationViews
// cameras, fixed-size storage.
#include "tiptrack/vision/camera_rig.hpp"

#include <array>
#include <limits>
#include <vector>

namespace tiptrack {

inline constexpr int kMaxTriangulationViews = 16;

struct PixelObservation {
  int camera = -1;     ///< index into the rig
  Vec2 pixel = Vec2::Zero();
  double sigma_px = 1.0;  ///< 1-σ pixel noise (isotropic), for the weights and the covariance
};

struct TriangulationOptions {
  int max_iterations = 20;
  double inlier_threshold_px = 3.0;  ///< consensus: reprojection error below which a camera supports a point
  double min_depth = 1e-3;           ///< m; a point behind (or this close to) a camera is rejected
};

struct TriangulationResult {
  bool ok = false;
  Vec3 point_world = Vec3::Constant(std::numeric_limits<double>::quiet_NaN());
  /// 3x3 covariance of point_world (m²) from the pixel noise; NaN for the thesis pair average.
  Mat3 covariance = Mat3::Constant(std::numeric_limits<double>::quiet_NaN());
  int observed = 0;  ///< usable observations (seen and undistortable)
  int used = 0;      ///< observations in the final solution (inliers)
  double rms_reprojection_px = std::numeric_limits<double>::quiet_NaN();  ///< over the used cameras
  int iterations = 0;
  /// Per rig camera (index = camera): NaN where the camera has no observation.
  std::array<double, kMaxTriangulationViews> reprojection_px{};
  std::array<double, kMaxTriangulationViews> ray_residual_m{};
  std::array<bool, kMaxTriangulationViews> inlier{};
  std::array<bool, kMaxTriangulationViews> observed_by{};
};

/// (a) Thesis §3.3.5: average of the adjacent-pair midpoints.
TriangulationResult triangulate_adjacent_pairs(const CameraRig& rig, const PixelObservation* observations,
                                               int count, const TriangulationOptions& options = {});
/// (b) N-view DLT + Gauss–Newton on every observation.
TriangulationResult triangulate_nview(const CameraRig& rig, const PixelObservation* observations, int count,
                                      const TriangulationOptions& options = {});
/// (c) Pair consensus, then (b) on the support. With two observations there is nothing to vote: it is (b).
TriangulationResult triangulate_robust(const CameraRig& rig, const PixelObservation* observations, int count,
                                       const TriangulationOptions& options = {});

inline TriangulationResult triangulate_adjacent_pairs(const CameraRig& rig, const std::vector<PixelObservation>& o,
                                                      const TriangulationOptions& options = {}) {
  return triangulate_adjacent_pairs(rig, o.data(), static_cast<int>(o.size()), options);
}
inline TriangulationResult triangulate_nview(const CameraRig& rig, const std::vector<PixelObservation>& o,
                                             const TriangulationOptions& options = {}) {
  return triangulate_nview(rig, o.data(), static_cast<int>(o.size()), options);
}
inline TriangulationResult triangulate_robust(const CameraRig& rig, const std::vector<PixelObservation>& o,
                                              const TriangulationOptions& options = {}) {
  return triangulate_robust(rig, o.data(), static_cast<int>(o.size()), options);
}

}  // namespace tiptrack
