#pragma once
// Pairwise stereo calibration of neighbouring cameras (thesis §3.1.4, §3.3.3): cv::stereoCalibrate with the
// intrinsics of each camera held at their single-camera values (CALIB_FIX_INTRINSIC), as the thesis does.
#include "tiptrack/vision/calib_single.hpp"

namespace tiptrack::vision {

struct StereoCalibration {
  /// x_right = T_right_left · x_left (OpenCV's R, T). Thesis Table 5 gives its inverse, T_left_right.
  Eigen::Isometry3d T_right_left = Eigen::Isometry3d::Identity();
  double rms_px = 0.0;  ///< OpenCV's stereo RMS over both images, px
  int view_count = 0;

  Eigen::Isometry3d T_left_right() const { return T_right_left.inverse(); }
  double baseline_m() const { return T_right_left.translation().norm(); }
  double rotation_deg() const;
};

/// left_views[i] and right_views[i] are the same board pose seen by both cameras.
StereoCalibration calibrate_stereo_pair(const std::vector<ImagePoints>& left_views,
                                        const std::vector<ImagePoints>& right_views, const ChessboardSpec& board,
                                        const SingleCalibration& left, const SingleCalibration& right);

}  // namespace tiptrack::vision
