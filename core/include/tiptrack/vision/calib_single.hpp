#pragma once
// Single-camera calibration (Zhang's method through cv::calibrateCamera; thesis §3.1.3, eq. 3.6–3.8).
#include "tiptrack/vision/calib_board.hpp"

#include <Eigen/Geometry>

#include <vector>

namespace tiptrack::vision {

/// OpenCV distortion vector (k1, k2, p1, p2, k3), dimensionless (thesis eq. 3.3: α_x=k1, α_y=k2, β=p).
using Distortion5 = Eigen::Matrix<double, 5, 1>;
/// σ of (fx, fy, cx, cy, k1, k2, p1, p2, k3): px for the first four, dimensionless after.
using IntrinsicSigma = Eigen::Matrix<double, 9, 1>;

struct SingleCalibrationOptions {
  bool fix_k3 = false;               ///< hold k3 at 0 (e.g. for a Kalibr radtan export)
  bool fix_aspect_ratio = false;     ///< fy/fx fixed at the initial guess
  bool zero_tangential = false;      ///< p1 = p2 = 0
};

struct SingleCalibration {
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  Distortion5 D = Distortion5::Zero();
  IntrinsicSigma sigma = IntrinsicSigma::Zero();
  int width = 0, height = 0;
  /// sqrt(Σ‖e‖² / number of corners) over all views: OpenCV's definition, px.
  double rms_px = 0.0;
  std::vector<double> view_rms_px;            ///< same, per view
  std::vector<Eigen::Isometry3d> T_cam_board; ///< per view: x_cam = T_cam_board · x_board (metres)
};

/// Calibrates one camera from ≥ 3 views of the board. Throws std::invalid_argument on bad input sizes.
SingleCalibration calibrate_single_camera(const std::vector<ImagePoints>& views, const ChessboardSpec& board,
                                          int width, int height, const SingleCalibrationOptions& options = {});

/// Pose of the board in one view of a camera with known intrinsics (cv::solvePnP, iterative):
/// x_cam = T_cam_board · x_board. Writes the view's RMS reprojection error (px, OpenCV's definition) if asked.
/// Throws std::invalid_argument if the corner count differs from the board's.
Eigen::Isometry3d estimate_board_pose(const ImagePoints& corners, const ChessboardSpec& board, const Eigen::Matrix3d& K,
                                      const Distortion5& D, double* rms_px = nullptr);

}  // namespace tiptrack::vision
