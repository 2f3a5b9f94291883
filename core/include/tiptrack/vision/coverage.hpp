#pragma once
// Coverage of a workspace by a camera rig: for every point of a regular grid, the number of cameras that see
// it (CameraRig::sees: in front, depth in range, inside the image and the lens' monotonic region), and the
// fractions of the grid seen by at least 2 and at least 3 cameras, i.e. where triangulation is possible and
// where one camera may be lost (line of sight, thesis §3.1.1) without losing the fix.
#include "tiptrack/vision/camera_rig.hpp"

#include <vector>

namespace tiptrack {

/// Axis-aligned box in world coordinates sampled at nx × ny × nz points (cell centres: the box is cut into
/// n equal cells per axis and each point is a cell centre, so each point stands for the same volume).
struct WorkspaceGrid {
  Vec3 minimum = Vec3::Constant(-0.25);
  Vec3 maximum = Vec3::Constant(0.25);
  int nx = 21, ny = 21, nz = 21;

  std::size_t size() const { return static_cast<std::size_t>(nx) * ny * nz; }
  /// Point of index (ix, iy, iz); flat index = (iz·ny + iy)·nx + ix.
  Vec3 point(int ix, int iy, int iz) const;
};

struct CoverageResult {
  std::vector<int> counts;  ///< per grid point, flat index (iz·ny + iy)·nx + ix
  double fraction_at_least_2 = 0.0;
  double fraction_at_least_3 = 0.0;
  double mean_count = 0.0;
};

CoverageResult compute_coverage(const CameraRig& rig, const WorkspaceGrid& grid, const VisibilityOptions& options);

}  // namespace tiptrack
