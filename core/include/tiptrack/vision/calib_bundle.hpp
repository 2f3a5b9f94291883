#pragma once
// Joint bundle adjustment of a multi-camera rig over all intrinsics, all camera poses and all board poses
// (Ceres), with the world frame defined by one board pose seen by every camera (thesis §3.1.5).
//
// Parameter blocks
//   intrinsics_c (9)   fx, fy, cx, cy [px], k1, k2, p1, p2, k3 — see calib_projection.hpp
//   camera_c (6)       rotation vector of R_world_cam [rad], camera centre C in world [m]
//   board_v (6)        rotation vector of R_world_board [rad], board origin in world [m]
// Residual of corner k of board view v in camera c (2 px):
//   X_w = R_world_board · X_k + t_world_board,  X_c = R_world_cam^T (X_w − C),  r = π(intr_c, X_c) − u_obs
// Gauge: board_ref is held at the identity, so world ≡ that board's frame (origin at its first corner, z into
// the board). Scale comes from the known square size. Camera centres are parameters, so their σ is read
// directly from the covariance.
// σ: ceres::Covariance gives (JᵀJ)⁻¹ for unit-variance residuals; it is scaled by the a-posteriori variance
// factor s² = Σr² / (m − n) (m residuals, n free parameters), i.e. the pixel noise estimated from the fit.
#include "tiptrack/vision/calib_single.hpp"

#include <string>
#include <vector>

namespace tiptrack::vision {

/// One camera's detections of one board pose.
struct BoardObservation {
  int camera = 0;
  int view = 0;  ///< board pose index (same index = same physical board pose for every camera)
  ImagePoints corners;
};

struct RigCameraEstimate {
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  Distortion5 D = Distortion5::Zero();
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();  ///< x_world = T_world_cam · x_cam
  int width = 0, height = 0;
};

struct BundleOptions {
  double huber_px = 0.0;      ///< Huber loss threshold in px; 0 = plain least squares
  bool fix_k3 = false;        ///< hold k3 constant
  bool compute_covariance = true;
  int max_iterations = 200;
};

using PoseSigma = Eigen::Matrix<double, 6, 1>;  ///< σ of rotation vector (rad, x y z) and position (m, x y z)

struct ViewResidual {
  int camera = 0;
  int view = 0;
  double rms_px = 0.0;  ///< sqrt(mean ‖e‖²) over this view's corners
  double max_px = 0.0;
};

struct BundleResult {
  std::vector<RigCameraEstimate> cameras;
  std::vector<IntrinsicSigma> intrinsic_sigma;  ///< per camera; zeros if covariance was not computed
  std::vector<PoseSigma> pose_sigma;            ///< per camera (T_world_cam); zeros for none
  std::vector<Eigen::Isometry3d> T_world_board; ///< per view index (identity for views never observed)
  std::vector<double> camera_rms_px;            ///< per camera, OpenCV's RMS definition
  std::vector<ViewResidual> view_residuals;
  int reference_view = 0;
  double rms_px = 0.0;
  double variance_factor = 0.0;  ///< s², px²: Σr² / (m − n)
  bool covariance_ok = false;
  bool converged = false;
  int iterations = 0;
  std::string report;  ///< Ceres' brief report
};

/// Initial rig from single-camera calibrations: T_world_cam = (T_cam_board of the reference view)⁻¹, each
/// board pose from the lowest-index camera that saw it. view_of[c][i] is the view index of
/// singles[c].T_cam_board[i]. Throws std::invalid_argument if some camera did not see the reference view.
struct RigInitialGuess {
  std::vector<RigCameraEstimate> cameras;
  std::vector<Eigen::Isometry3d> T_world_board;
};
RigInitialGuess initial_rig_from_single(const std::vector<SingleCalibration>& singles,
                                        const std::vector<std::vector<int>>& view_of, int reference_view,
                                        int view_count);

/// Chooses the reference view: among views seen by all cameras, the one whose worst single-camera view RMS
/// is smallest. Returns -1 if no view is seen by every camera.
int choose_reference_view(const std::vector<SingleCalibration>& singles,
                          const std::vector<std::vector<int>>& view_of, int view_count);

/// Runs the joint adjustment. Throws std::invalid_argument on inconsistent input.
BundleResult bundle_adjust_rig(const ChessboardSpec& board, const RigInitialGuess& initial,
                               const std::vector<BoardObservation>& observations, int reference_view,
                               const BundleOptions& options = {});

}  // namespace tiptrack::vision
