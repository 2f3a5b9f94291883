#include "tiptrack/vision/calib_detect.hpp"

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace tiptrack::vision {
namespace {

/// Rejection threshold of the grid check (calib_detect.hpp).
constexpr double kMaxGridIrregularity = 0.3;


/// Mean gray level of the 3×3 pixels around p (bilinear; p is inside the grid, hence inside the image).
double mean_gray_around(const cv::Mat& gray, const cv::Point2f& p) {
  cv::Mat patch;
  cv::getRectSubPix(gray, cv::Size(3, 3), p, patch, CV_32F);
  return cv::mean(patch)[0];
}

/// Mirrored readings (possible from the sector-based detector) are undone by reversing every row: a board seen
/// from its printed side has its x (along a row) and y (along a column) in the image's orientation, i.e.
/// (c[1] − c[0]) × (c[cols] − c[0]) > 0 in pixel coordinates (x right, y down). Returns true if it reordered.
bool undo_mirror(const ChessboardSpec& board, std::vector<cv::Point2f>& corners) {
  const std::size_t cols = static_cast<std::size_t>(board.inner_cols);
  const cv::Point2f along_row = corners[1] - corners[0];
  const cv::Point2f along_column = corners[cols] - corners[0];
  if (along_row.x * along_column.y - along_row.y * along_column.x >= 0.0f) return false;
  for (std::size_t row = 0; row < static_cast<std::size_t>(board.inner_rows); ++row)
    std::reverse(corners.begin() + static_cast<std::ptrdiff_t>(row * cols),
                 corners.begin() + static_cast<std::ptrdiff_t>((row + 1) * cols));
  return true;
}

/// Turns the grid by 180° when the first inner square (between corners 0, 1, cols and cols + 1) is lighter
/// than the last one (between the last four corners); see calib_detect.hpp. Returns true if it reordered.
bool put_dark_square_at_corner_zero(const cv::Mat& gray, const ChessboardSpec& board, std::vector<cv::Point2f>& corners) {
  if ((board.inner_cols + board.inner_rows) % 2 == 0) return false;  // symmetric board: nothing to decide
  const std::size_t n = corners.size();
  const std::size_t cols = static_cast<std::size_t>(board.inner_cols);
  const cv::Point2f first_centre = 0.25f * (corners[0] + corners[1] + corners[cols] + corners[cols + 1]);
  const cv::Point2f last_centre =
      0.25f * (corners[n - 1] + corners[n - 2] + corners[n - 1 - cols] + corners[n - 2 - cols]);
  if (mean_gray_around(gray, first_centre) <= mean_gray_around(gray, last_centre)) return false;
  std::reverse(corners.begin(), corners.end());
  return true;
}

/// Largest second difference of the grid along its rows and columns, relative to the local corner spacing:
/// |c[k−1] − 2c[k] + c[k+1]| / (|c[k+1] − c[k−1]| / 2), and the corner where it occurs.
double grid_irregularity(const ChessboardSpec& board, const std::vector<cv::Point2f>& corners, int* worst_corner) {
  double worst = 0.0;
  const auto check = [&](int before, int at, int after) {
    const cv::Point2f second = corners[static_cast<std::size_t>(before)] - 2.0f * corners[static_cast<std::size_t>(at)] +
                               corners[static_cast<std::size_t>(after)];
    const double half_span = 0.5 * cv::norm(corners[static_cast<std::size_t>(after)] - corners[static_cast<std::size_t>(before)]);
    const double value = half_span > 0.0 ? cv::norm(second) / half_span : std::numeric_limits<double>::infinity();
    if (value > worst) {
      worst = value;
      *worst_corner = at;
    }
  };
  const int cols = board.inner_cols, rows = board.inner_rows;
  for (int row = 0; row < rows; ++row)
    for (int col = 1; col + 1 < cols; ++col) check(row * cols + col - 1, row * cols + col, row * cols + col + 1);
  for (int col = 0; col < cols; ++col)
    for (int row = 1; row + 1 < rows; ++row) check((row - 1) * cols + col, row * cols + col, (row + 1) * cols + col);
  return worst;
}

}  // namespace

CornerDetection detect_chessboard(const cv::Mat& image, const ChessboardSpec& board) {
  board.validate();
  CornerDetection result;
  if (image.empty()) {
    result.reason = "empty image";
    return result;
  }
  result.width = image.cols;
  result.height = image.rows;
  cv::Mat gray;
  if (image.channels() == 3)
    cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  else if (image.channels() == 1)
    gray = image;
  else {
    result.reason = "unsupported channel count " + std::to_string(image.channels());
    return result;
  }
  if (gray.depth() != CV_8U) {
    result.reason = "not an 8-bit image";
    return result;
  }
  const cv::Size pattern(board.inner_cols, board.inner_rows);
  std::vector<cv::Point2f> corners;
  // The passes of calib_detect.hpp, cheapest first.
  if (cv::findChessboardCorners(gray, pattern, corners, cv::CALIB_CB_ADAPTIVE_THRESH)) {
    result.method = CornerDetection::Method::kClassic;
  } else if (cv::findChessboardCornersSB(gray, pattern, corners, 0)) {
    result.method = CornerDetection::Method::kSectorBased;
  } else if (cv::findChessboardCorners(gray, pattern, corners, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE)) {
    result.method = CornerDetection::Method::kClassic;
  } else {
    result.reason = "no " + std::to_string(board.inner_cols) + "x" + std::to_string(board.inner_rows) +
                    " chessboard found (whole board must be visible)";
    return result;
  }
  const bool unmirrored = undo_mirror(board, corners);
  const bool turned = put_dark_square_at_corner_zero(gray, board, corners);
  result.reordered = unmirrored || turned;
  // Sub-pixel refinement. The search window must stay inside one square: half-width 5 px (11×11, as
  // OpenCV's stereo sample) unless the squares are smaller than ~12 px, then a third of the corner spacing.
  double min_spacing = 1e9;
  for (int row = 0; row < board.inner_rows; ++row)
    for (int col = 0; col + 1 < board.inner_cols; ++col) {
      const cv::Point2f d = corners[row * board.inner_cols + col + 1] - corners[row * board.inner_cols + col];
      min_spacing = std::min(min_spacing, std::hypot(static_cast<double>(d.x), static_cast<double>(d.y)));
    }
  const int half_window = std::clamp(static_cast<int>(min_spacing / 3.0), 2, 5);
  cv::cornerSubPix(gray, corners, cv::Size(half_window, half_window), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-3));
  int worst_corner = 0;
  result.grid_irregularity = grid_irregularity(board, corners, &worst_corner);
  if (result.grid_irregularity > kMaxGridIrregularity) {
    result.reason = "irregular corner grid (corner " + std::to_string(worst_corner) + " is off its neighbours' line by " +
                    std::to_string(result.grid_irregularity).substr(0, 4) + " of the corner spacing): mis-detected";
    return result;
  }
  result.found = true;
  result.corners.resize(static_cast<Eigen::Index>(corners.size()), 2);
  for (std::size_t k = 0; k < corners.size(); ++k)
    result.corners.row(static_cast<Eigen::Index>(k)) << corners[k].x, corners[k].y;
  return result;
}

CornerDetection detect_chessboard_file(const std::string& path, const ChessboardSpec& board) {
  const cv::Mat image = cv::imread(path, cv::IMREAD_GRAYSCALE);
  if (image.empty()) {
    CornerDetection result;
    result.reason = "unreadable image file";
    return result;
  }
  return detect_chessboard(image, board);
}

}  // namespace tiptrack::vision
