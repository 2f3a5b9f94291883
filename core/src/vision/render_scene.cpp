// Scene description of the synthetic renderer (render_scene.hpp).
#include "tiptrack/vision/render_scene.hpp"

#include <cmath>
#include <stdexcept>

namespace tiptrack::vision {

ToolModel ToolModel::ir_pen() {
  ToolModel tool;
  tool.markers.push_back(SphereMarker{"tip", Vec3::Zero(), 0.004, 220.0});
  tool.markers.push_back(SphereMarker{"shaft", Vec3(0.0, 0.0, 0.120), 0.005, 50.0});
  return tool;
}

void CheckerboardTarget::validate() const {
  if (squares_cols < 2 || squares_rows < 2) throw std::invalid_argument("checkerboard needs at least 2x2 squares");
  if (!(square_m > 0.0)) throw std::invalid_argument("checkerboard square_m must be > 0");
  if (!(border_m >= 0.0)) throw std::invalid_argument("checkerboard border_m must be >= 0");
}

ChessboardSpec CheckerboardTarget::inner_corners() const {
  ChessboardSpec spec;
  spec.inner_cols = squares_cols - 1;
  spec.inner_rows = squares_rows - 1;
  spec.square_m = square_m;
  return spec;
}

std::optional<double> CheckerboardTarget::radiance_at(double x, double y) const {
  // Outer corner at (−s, −s): square index counted from there.
  const double u = x / square_m + 1.0;
  const double v = y / square_m + 1.0;
  if (u < 0.0 || v < 0.0 || u >= squares_cols || v >= squares_rows) {
    const double margin = border_m / square_m;
    if (u < -margin || v < -margin || u >= squares_cols + margin || v >= squares_rows + margin) return std::nullopt;
    return light_dn;
  }
  const int i = static_cast<int>(std::floor(u));
  const int j = static_cast<int>(std::floor(v));
  return ((i + j) % 2 == 0) ? dark_dn : light_dn;
}

bool ImageOccluder::contains(const Vec2& p) const {
  // Even-odd rule (W. R. Franklin's crossing test).
  bool inside = false;
  const std::size_t n = polygon.size();
  for (std::size_t i = 0, j = n - 1; i < n; j = i++) {
    const Vec2& a = polygon[i];
    const Vec2& b = polygon[j];
    if (((a.y() > p.y()) != (b.y() > p.y())) &&
        (p.x() < (b.x() - a.x()) * (p.y() - a.y()) / (b.y() - a.y()) + a.x())) {
      inside = !inside;
    }
  }
  return inside;
}

}  // namespace tiptrack::vision
