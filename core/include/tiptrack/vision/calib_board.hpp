#pragma once
// Chessboard calibration target: inner-corner grid and its 3-D corner coordinates in the board frame.
//
// Board frame (thesis §3.1.3): origin at the first detected inner corner, x along a row (increasing column),
// y along a column (increasing row), z = x × y into the board. Corner k = row * inner_cols + col sits at
// (col·s, row·s, 0). This is the order cv::findChessboardCorners returns for patternSize(inner_cols, inner_rows);
// calib_detect.hpp makes it hold for every view (corner 0 next to the dark corner square when the square counts
// differ in parity).
#include <Eigen/Core>

#include <vector>

namespace tiptrack::vision {

/// N×2 image points in pixels (x right, y down; pixel centres at integers, as OpenCV).
using ImagePoints = Eigen::Matrix<double, Eigen::Dynamic, 2>;
/// N×3 points in metres.
using ObjectPoints = Eigen::Matrix<double, Eigen::Dynamic, 3>;

struct ChessboardSpec {
  int inner_cols = 9;      ///< inner corners along a row
  int inner_rows = 6;      ///< inner corners along a column
  double square_m = 0.024; ///< square edge, metres

  /// Throws std::invalid_argument unless cols, rows >= 2 and square > 0.
  void validate() const;
  int corner_count() const { return inner_cols * inner_rows; }
  /// Corner coordinates in the board frame, in detection order (see file comment).
  ObjectPoints object_points() const;
};

}  // namespace tiptrack::vision
