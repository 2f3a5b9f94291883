#pragma once
// Multi-camera rig calibration from board observations, end to end: single-camera Zhang per camera
// (calib_single.hpp; on a subset of the views when there are many) → the world frame from one board pose seen
// by every camera (thesis §3.1.5) → initial rig → joint bundle adjustment (calib_bundle.hpp). The C++ counterpart of rig/tiptrack/vision_calibration/pipeline.py
// without the pairwise stereo report.
//
// Registration to the navigation frame (thesis §3.1.5 aligns the world frame with the SDINS navigation frame):
// the calibrated world frame *is* the frame of the reference board pose (origin at its first inner corner, x
// along a row, y along a column, z into the board). When that board pose is known in the navigation frame — the
// board set on the tool holder, or on any fixture whose pose in the navigation frame is known — then
//     T_nav_world = T_nav_board(reference pose),
// exactly, with no further estimation. to_camera_rig() takes it as an input.
#include "tiptrack/vision/calib_bundle.hpp"
#include "tiptrack/vision/camera_rig.hpp"

#include <string>
#include <vector>

namespace tiptrack::vision {

struct ImageSize {
  int width = 0, height = 0;
};

struct RigCalibrationOptions {
  SingleCalibrationOptions single;
  /// Zhang's calibration of a camera uses at most this many of its views, evenly spread over its view order
  /// (0 = all); the board poses of its other views come from cv::solvePnP with those intrinsics. They only
  /// start the joint adjustment, which uses every view. (cv::calibrateCamera builds a dense Jacobian, so its
  /// time grows with the cube of the view count: ≈ 3 s for 85 views of 56 corners.)
  int max_single_views = 20;
  /// Several observations of one (camera, view) are frames of a static board. true: the joint adjustment gets
  /// their mean, as one observation (its σ do not credit the averaging: conservative). false: every frame, each
  /// with full weight, which is right only for independent noise: on rendered boards most of the corner error
  /// (≈ 0.06 px) is the same in every frame, and weighting 30 frames of the registration view that way biased
  /// the focal lengths by ≈ 0.05 % (docs/calibration.md).
  bool average_repeated_frames = true;
  BundleOptions bundle;
  /// Board pose (view index) that defines the world frame; −1 = choose_reference_view() (best-fitting pose
  /// seen by every camera). A registration pose known in the navigation frame is given here.
  int reference_view = -1;
};

struct RigCalibration {
  /// Per camera: Zhang on its (at most max_single_views) views; T_cam_board and view_rms_px extended to all its
  /// views in increasing view order (solvePnP for the views Zhang did not use). rms_px and σ are Zhang's.
  std::vector<SingleCalibration> singles;
  std::vector<std::vector<int>> view_of;    ///< view_of[c][i]: view index of singles[c].T_cam_board[i]
  int reference_view = -1;
  BundleResult bundle;
};

/// Calibrates the rig. Camera indices 0..N−1 with N = sizes.size(); view indices 0..view_count−1. Several
/// observations of one (camera, view) are frames of a static board: Zhang uses their mean, the joint adjustment
/// their mean or every frame (average_repeated_frames). Throws std::invalid_argument when a camera has fewer
/// than 3 views, when no view is seen by every camera, or when the chosen reference view is not seen by all.
RigCalibration calibrate_rig(const ChessboardSpec& board, const std::vector<ImageSize>& sizes, int view_count,
                             const std::vector<BoardObservation>& observations,
                             const RigCalibrationOptions& options = {});

/// The calibrated rig as a CameraRig (skew 0, k1 k2 p1 p2 k3), with the registration T_nav_world (see top).
CameraRig to_camera_rig(const BundleResult& bundle, const std::vector<std::string>& names,
                        const Eigen::Isometry3d& T_nav_world);

}  // namespace tiptrack::vision
