#include "tiptrack/vision/calib_board.hpp"

#include <stdexcept>
#include <string>

namespace tiptrack::vision {

void ChessboardSpec::validate() const {
  if (inner_cols < 2 || inner_rows < 2)
    throw std::invalid_argument("chessboard needs at least 2x2 inner corners, got " + std::to_string(inner_cols) +
                                "x" + std::to_string(inner_rows));
  if (!(square_m > 0.0)) throw std::invalid_argument("chessboard square size must be positive");
}

ObjectPoints ChessboardSpec::object_points() const {
  ObjectPoints points(corner_count(), 3);
  for (int row = 0; row < inner_rows; ++row)
    for (int col = 0; col < inner_cols; ++col)
      points.row(row * inner_cols + col) << col * square_m, row * square_m, 0.0;
  return points;
}

}  // namespace tiptrack::vision
