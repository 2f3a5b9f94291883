#include "tiptrack/vision/calib_detect.hpp"

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>

namespace tiptrack::vision {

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
  const int flags = cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE;
  if (!cv::findChessboardCorners(gray, pattern, corners, flags)) {
    result.reason = "no " + std::to_string(board.inner_cols) + "x" + std::to_string(board.inner_rows) +
                    " chessboard found (whole board must be visible)";
    return result;
  }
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
