#pragma once
// Accuracy of a calibrated rig against the truth it was simulated from.
//
// Both rigs are compared in the navigation frame: a point or camera centre X_world of a rig is T_nav_world · X
// of that rig (the estimate's T_nav_world is its registration, calib_rig.hpp). Per camera: the focal-length
// and principal-point errors (px and relative) beside the bundle's σ, the camera-centre error (m) in the
// navigation frame and in the calibrated world axes (the axes of the bundle's σ), and the orientation error.
//
// Held-out board poses: every inner corner seen by ≥ 2 cameras is triangulated (triangulation.hpp, N-view DLT +
// Gauss–Newton, all observing cameras) three ways, which separates the two sources of error:
//   measured     — the observed corners through the calibrated rig (what a user gets);
//   calibration  — the exact projections of the true corner, through the calibrated rig (the calibration's
//                  error alone, no measurement noise);
//   noise floor  — the observed corners through the true rig (the measurement noise alone, no calibration
//                  error); its predicted value is the RMS of sqrt(trace Σ) from the triangulation covariance
//                  for the given pixel σ.
// RMS errors are 3-D: sqrt(mean ‖X̂ − X‖²), metres; per-axis RMS in navigation axes.
#include "tiptrack/vision/calib_bundle.hpp"
#include "tiptrack/vision/calib_rig.hpp"
#include "tiptrack/vision/calib_synthetic_rig.hpp"
#include "tiptrack/vision/camera_rig.hpp"

#include <string>
#include <vector>

namespace tiptrack::vision {

struct CameraAccuracy {
  std::string name;
  double fx_error_px = 0, fy_error_px = 0, cx_error_px = 0, cy_error_px = 0;  ///< estimate − truth
  double fx_error_rel = 0, fy_error_rel = 0;                                  ///< / truth
  double fx_sigma_px = 0, fy_sigma_px = 0, cx_sigma_px = 0, cy_sigma_px = 0;  ///< bundle σ
  Vec3 centre_error_nav_m = Vec3::Zero();    ///< estimate − truth, navigation axes
  Vec3 centre_error_world_m = Vec3::Zero();  ///< the same in the calibrated world axes
  Vec3 centre_sigma_world_m = Vec3::Zero();  ///< bundle σ of the centre (calibrated world axes)
  double rotation_error_rad = 0;             ///< angle of R̂ᵀR between the camera orientations (nav)

  double centre_error_m() const { return centre_error_nav_m.norm(); }
};

struct TriangulatedCornerErrors {
  int points = 0;
  double rms_m = 0;                  ///< 3-D RMS
  Vec3 rms_axis_m = Vec3::Zero();    ///< per navigation axis
  double max_m = 0;
  double predicted_rms_m = 0;        ///< sqrt(mean trace Σ) for the pixel σ given (through the rig used)
};

struct RigAccuracy {
  std::vector<CameraAccuracy> cameras;
  double worst_focal_rel = 0;  ///< largest |fx|, |fy| relative error over the cameras
  double worst_centre_m = 0;   ///< largest camera-centre error
  TriangulatedCornerErrors held_out;              ///< measured (see top)
  TriangulatedCornerErrors held_out_calibration;  ///< calibration error alone
  TriangulatedCornerErrors held_out_noise_floor;  ///< measurement noise alone
  /// Measured, split by the number of cameras that observed the corner (index = that number, 0 and 1 empty).
  std::vector<TriangulatedCornerErrors> held_out_by_camera_count;
};

/// Compares `estimate` (from `bundle`, same camera order as `truth`) with `truth`. `held_out` are observations
/// of views ≥ wave.calibration_view_count; sigma_px is the pixel σ given to the triangulation (it sets the
/// predicted covariance only, not the estimate). Throws std::invalid_argument on mismatched rigs.
RigAccuracy assess_rig_calibration(const CameraRig& truth, const CameraRig& estimate, const BundleResult& bundle,
                                   const BoardWave& wave, const std::vector<BoardObservation>& held_out,
                                   double sigma_px);

struct WaveCalibration {
  RigCalibration calibration;
  CameraRig estimate;  ///< the calibrated rig, registered to the navigation frame
  RigAccuracy accuracy;
};

/// The acceptance procedure on a board wave: splits `observations` into calibration and held-out views,
/// calibrates with the registration view as the world frame (options.reference_view is overridden), registers
/// the world to the navigation frame with the registration board's known pose,
///     T_nav_world = T_nav_world(truth) · T_world_board(truth, registration view),
/// and assesses the result against the truth (sigma_px as in assess_rig_calibration).
WaveCalibration calibrate_and_assess(const CameraRig& truth, const BoardWave& wave,
                                     const std::vector<BoardObservation>& observations, RigCalibrationOptions options,
                                     double sigma_px);

}  // namespace tiptrack::vision
