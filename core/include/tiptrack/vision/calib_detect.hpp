#pragma once
// Chessboard corner detection: cv::findChessboardCorners followed by cv::cornerSubPix refinement.
//
// Passes, cheapest first, until one finds the grid; cv::cornerSubPix then refines whatever was found:
//  1. cv::findChessboardCorners with an adaptive threshold: instant on photographs of a well-lit board;
//  2. the sector-based cv::findChessboardCornersSB, for small boards: the classic detector (quads of a
//     binarised, dilated image) misses many boards with squares under ~12 px, as the thesis rig's 320×240
//     cameras see the 50 mm squares (8–12 px). Its own corners (≈ 0.15 px on rendered boards, against ≈ 0.06 px
//     after cornerSubPix) only start the refinement. It may report the grid mirrored or turned; the order rules
//     below undo both;
//  3. cv::findChessboardCorners with adaptive threshold and histogram normalisation (uneven lighting). It is
//     last because it is slow to fail (≈ 0.5 s on a small, noisy board: the normalisation amplifies the noise
//     into spurious quads).
// Grid check: a perspective view of a board, even through the thesis lenses, bends its rows and columns
// slowly; the largest second difference |c[k−1] − 2c[k] + c[k+1]| along a row or column is ≤ 0.19 of the corner
// spacing over 278 rendered thesis-rig views (truth grids ≤ 0.16). A detection above 0.3 is rejected as
// mis-detected (the one such case seen: a strongly foreshortened board whose sector-based corner was 3.4 px off,
// out of reach of the 5×5 refinement window; irregularity 0.43).
//
// Corner order: row by row as ChessboardSpec (k = row·inner_cols + col), x along a row and y along a column in
// the image's orientation ((c[1] − c[0]) × (c[cols] − c[0]) > 0: the board seen from its printed side, z = x × y
// pointing away from the camera; a mirrored reading has every row reversed). For a board whose square counts differ
// in parity (inner_cols + inner_rows odd, e.g. 8×7 or 9×6 inner corners), the two 180°-rotated readings of the
// grid are told apart by colour: the first inner square (between corners 0, 1, cols and cols + 1) is dark and the
// last one (between the last four corners) light; equivalently the corner square diagonally beyond corner 0 is
// dark. Only squares inside the grid are sampled, so this holds for a board whose border or outer squares are
// cut by the image edge. This is the order cv::findChessboardCorners normally reports (it starts at a dark
// corner square) and that of the renderer's CheckerboardTarget; the check makes it hold for every view, which
// stereo and the joint adjustment need (the same physical corner must carry the same index in every camera).
// Boards with both counts of the same parity are symmetric under 180° and keep OpenCV's order.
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
  enum class Method { kNone, kClassic, kSectorBased };
  Method method = Method::kNone;  ///< which detector found the grid (cornerSubPix refines either)
  bool reordered = false;  ///< the grid was unmirrored or turned by 180° by the order rules
  double grid_irregularity = 0.0;  ///< largest relative second difference of the grid (see above)
};

/// Detects the board in an 8-bit gray or BGR image. Never throws for a missing board: reports a reason.
CornerDetection detect_chessboard(const cv::Mat& image, const ChessboardSpec& board);

/// Reads the image file (cv::imread, grayscale) then detects. An unreadable file is reported, not thrown.
CornerDetection detect_chessboard_file(const std::string& path, const ChessboardSpec& board);

}  // namespace tiptrack::vision
