#pragma once
// Chessboard corner detection: cv::findChessboardCorners followed by cv::cornerSubPix refinement.
#include "tiptrack/vision/calib_board.hpp"

#include <opencv2/core.hpp>

#include <string>

namespace tiptrack::vision {

struct CornerDetection {
  bool found = false;
  ImagePoints corners;  ///< corner_count() × 2 when found, detection order of ChessboardSpec
  std::string reason;   ///< why not found (empty when found)
  int width = 0;        ///< image size, px (0 when unreadable)
  int height = 0;
};

/// Detects the board in an 8-bit gray or BGR image. Never throws for a missing board: reports a reason.
CornerDetection detect_chessboard(const cv::Mat& image, const ChessboardSpec& board);

/// Reads the image file (cv::imread, grayscale) then detects. An unreadable file is reported, not thrown.
CornerDetection detect_chessboard_file(const std::string& path, const ChessboardSpec& board);

}  // namespace tiptrack::vision
