#pragma once
// What the synthetic renderer draws: a flat background, an optional checkerboard, the tool (an IR-lit tip and
// shaft markers, all spheres of uniform radiance) and image-space occluders. Lengths in metres, radiances in
// 8-bit digital numbers (DN, the value a noiseless pixel fully covered by the surface would read).
//
// Tool frame: origin at the tip sphere's centre (the tool tip), +z along the shaft towards the hand. The tool
// pose is a function of time, T_world_tool(t) (maps tool coordinates to world), so that the renderer can
// average sub-frames over the exposure (motion blur) and expose interlaced fields at different times.
//
// Checkerboard (thesis §3.3.2: 8×9 squares of 50 mm by default): squares_cols × squares_rows squares in the
// board plane z = 0. Board frame as calib_board.hpp's ChessboardSpec: origin at the first inner corner, x along
// a row, y along a column, z = x × y into the board; the outer squares therefore start at (−s, −s). Square
// (i, j) (column i, row j, counted from the outer corner) is dark when i + j is even, so the inner corner k =
// row·inner_cols + col sits at (col·s, row·s, 0) in the order cv::findChessboardCorners reports. Around the
// squares runs a light border of width border_m (the white margin of a printed target, radiance light_dn);
// cv::findChessboardCorners needs it to separate the outer dark squares from a dark background.
#include "tiptrack/common/types.hpp"
#include "tiptrack/vision/calib_board.hpp"
#include "tiptrack/vision/camera_model.hpp"

#include <Eigen/Geometry>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace tiptrack::vision {

/// A sphere of uniform radiance on the tool: its image is the (distorted) projection of its outline.
struct SphereMarker {
  std::string name;
  Vec3 centre_tool = Vec3::Zero();  ///< centre in the tool frame, m
  double radius_m = 0.004;
  double radiance_dn = 220.0;
};

/// Markers in drawing/reporting order; by convention index 0 is the IR-lit tip.
struct ToolModel {
  std::vector<SphereMarker> markers;

  /// The default pen: an IR-LED tip sphere of radius 4 mm (220 DN) at the origin and a retro-reflective shaft
  /// sphere of radius 5 mm (50 DN) 120 mm up the shaft, so that vision also measures the tool axis. On a
  /// 20 DN background the shaft marker's flux is (50−20)·5² / ((220−20)·4²) ≈ 0.23 of the tip's at equal
  /// depth, and stays below 0.5 of it unless the shaft marker is more than 32 % nearer the camera than the tip
  /// (the 120 mm shaft pointing straight at a camera closer than 0.38 m): the trackers tell the two apart by
  /// brightness (detect_tracker.hpp).
  static ToolModel ir_pen();
};

using ToolPoseAtTime = std::function<Eigen::Isometry3d(double t_s)>;

struct CheckerboardTarget {
  int squares_cols = 9;       ///< squares along a row (x)
  int squares_rows = 8;       ///< squares along a column (y)
  double square_m = 0.050;
  Eigen::Isometry3d T_world_board = Eigen::Isometry3d::Identity();
  double dark_dn = 30.0;
  double light_dn = 200.0;
  double border_m = 0.025;  ///< light margin around the squares (0 = squares only)

  /// Throws std::invalid_argument unless both counts ≥ 2, square > 0 and border ≥ 0.
  void validate() const;
  /// The inner-corner grid in calib_board.hpp's convention ((squares_cols−1) × (squares_rows−1)).
  ChessboardSpec inner_corners() const;
  /// Radiance of the board point (x, y) in board coordinates (outside the board and its border: nullopt).
  std::optional<double> radiance_at(double x, double y) const;
};

/// An occluder drawn in the image (e.g. a finger close to the lens): a polygon in pixel coordinates (even-odd
/// rule), of uniform radiance, in front of everything.
struct ImageOccluder {
  std::vector<Vec2> polygon;
  double radiance_dn = 10.0;
  bool contains(const Vec2& pixel) const;
};

struct RenderScene {
  double background_dn = 20.0;
  std::optional<CheckerboardTarget> board;
  ToolModel tool;
  ToolPoseAtTime T_world_tool;  ///< empty → no tool in the scene
  std::vector<ImageOccluder> occluders;
};

}  // namespace tiptrack::vision
