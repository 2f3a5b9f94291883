#include "tiptrack/vision/coverage.hpp"

#include <stdexcept>

namespace tiptrack {

Vec3 WorkspaceGrid::point(int ix, int iy, int iz) const {
  const Vec3 extent = maximum - minimum;
  return minimum + Vec3(extent.x() * (ix + 0.5) / nx, extent.y() * (iy + 0.5) / ny, extent.z() * (iz + 0.5) / nz);
}

CoverageResult compute_coverage(const CameraRig& rig, const WorkspaceGrid& grid, const VisibilityOptions& options) {
  if (grid.nx < 1 || grid.ny < 1 || grid.nz < 1) throw std::invalid_argument("coverage grid needs ≥ 1 point per axis");
  if (!(grid.maximum.array() >= grid.minimum.array()).all()) {
    throw std::invalid_argument("coverage grid maximum must not be below its minimum");
  }
  CoverageResult result;
  result.counts.resize(grid.size());
  std::size_t at_least_2 = 0, at_least_3 = 0, total = 0;
  for (int iz = 0; iz < grid.nz; ++iz) {
    for (int iy = 0; iy < grid.ny; ++iy) {
      for (int ix = 0; ix < grid.nx; ++ix) {
        const int count = rig.count_seeing(grid.point(ix, iy, iz), options);
        result.counts[(static_cast<std::size_t>(iz) * grid.ny + iy) * grid.nx + ix] = count;
        at_least_2 += count >= 2 ? 1 : 0;
        at_least_3 += count >= 3 ? 1 : 0;
        total += static_cast<std::size_t>(count);
      }
    }
  }
  const double n = static_cast<double>(grid.size());
  result.fraction_at_least_2 = at_least_2 / n;
  result.fraction_at_least_3 = at_least_3 / n;
  result.mean_count = total / n;
  return result;
}

}  // namespace tiptrack
