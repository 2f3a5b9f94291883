#pragma once
// The measured world of one simulated trial, shared by every filter run on it (the benchmark runs six
// filters on one set of inputs): the IMU stream and the camera fixes, made for real from a trajectory.
//
//  1. Trajectory (core/sim) placed in the rig's workspace: origin = T_nav_world · workspace centre.
//  2. IMU synthesis (sim::ImuSynthesizer, with the spec's sampling jitter) and the spec's error model
//     (imu::ImuErrorModel, every error term on, a unit drawn from the spec), then what the station does with
//     a calibrated unit: the known output low-pass inverted (fusion/imu_bandwidth_compensator.hpp) and the
//     deterministic and thermal model inverted (ImuErrorModel::correct). What remains: white noise, bias
//     instability (GM bank), rate random walk, quantization, jitter, and what the compensation leaves; and,
//     when asked (SimTrialOptions::*_calibration_scale_error), the scale error of a corrupted calibration.
//  3. Rendering of every camera of the rig at the camera rate (vision::FrameRenderer: motion blur, defocus,
//     shot and read noise) of the default pen (tip and shaft spheres); an occluded camera's frame is rendered
//     with an occluder over the whole image.
//  4. Detection (vision::FrameSetTracker, the sub-pixel detector by default, started at the known first-
//     frame pixels of the reference holder, thesis §3.3.4), per camera and marker.
//  5. Triangulation (triangulate_robust: pair consensus then N-view Gauss–Newton) of the tip and, when seen
//     by ≥ 2 cameras, of the shaft marker → TipPositionMeasurement (nav frame, covariance from the pixel σ)
//     and ShaftDirectionMeasurement (unit vector tip → shaft marker, covariance (Σ_tip + Σ_shaft)/L² in the
//     plane perpendicular to it). A fix whose reprojection residuals are inconsistent with its pixel σ
//     (Σ (r_i/σ_i)² beyond the χ²_{2n−3} 0.999 quantile, n cameras used) is not sent: a biased pixel.
//  A fix is delivered to the filters at the first IMU epoch at or after mid-exposure + camera_latency_s.
// No shortcut: the filters never see a true pixel; the truth is used only for the initial state (the
// reference holder), the tracker's known start and the metrics.
// Seeds, from options.seed = s: trajectory s, unit parameters s + 101, model noise s + 202, sampling jitter
// s + 303, render noise s + 404, initial-state error s + 505.
#include "tiptrack/fusion/tip_filter.hpp"
#include "tiptrack/imu/imu_error_model.hpp"
#include "tiptrack/imu/imu_spec.hpp"
#include "tiptrack/fusion/sim_trial_options.hpp"
#include "tiptrack/vision/camera_rig.hpp"

#include <functional>
#include <memory>
#include <vector>

namespace tiptrack::trial {

/// What vision delivered over the trial.
struct VisionSummary {
  int frame_sets = 0;
  int tip_fixes = 0;           ///< frame sets with a triangulated tip (≥ 2 cameras)
  int shaft_fixes = 0;
  std::vector<int> tips_found_per_camera;
  double fix_error_rms_m = 0.0;  ///< triangulated tip vs truth at mid-exposure
  double fix_error_max_m = 0.0;
  double mean_cameras_used = 0.0;
  double fix_nees_mean = 0.0;    ///< of the fixes against their own covariance (3 dof when consistent)
};

struct TrialInputs {
  SimTrialOptions options;
  CameraRig rig;
  imu::ImuSpec spec;
  std::shared_ptr<imu::ImuErrorModel> model;
  std::vector<ImuIncrement> increments;     ///< what the filters get, epochs 1..N at index k − 1
  std::vector<ImuIncrement> exact;          ///< error-free increments, same indexing (for the PCRB)
  std::vector<KinematicState> imu_truth;    ///< IMU point, epochs 0..N
  std::vector<KinematicState> tip_truth;    ///< tool tip, epochs 0..N
  std::vector<fusion::TipPositionMeasurement> tips;         ///< in time order
  std::vector<std::int64_t> tip_delivery_epoch;             ///< same indexing
  std::vector<fusion::ShaftDirectionMeasurement> shafts;
  std::vector<std::int64_t> shaft_delivery_epoch;
  fusion::TipInitialState initial;
  VisionSummary vision;

  std::int64_t epochs() const { return static_cast<std::int64_t>(increments.size()); }
  double epoch_time_s(std::int64_t k) const { return ns_to_seconds(k == 0 ? initial.t_ns : increments[k - 1].t_ns); }
};

/// Progress of make_trial_inputs: fraction of the frame sets rendered, in [0, 1].
using TrialProgress = std::function<void(double fraction)>;

/// Throws std::invalid_argument for invalid options (SimTrialOptions::validate, unknown trajectory, an IMU
/// rate that is not the spec's).
TrialInputs make_trial_inputs(const SimTrialOptions& options, const TrialProgress& progress = {});

/// Re-time the delivery of the fixes for another camera latency (the vision itself is unchanged): with 0 every
/// fix reaches the filter at the first epoch at or after its mid-exposure, the on-time case of the PCRB
/// (fusion/pcrb.hpp assigns each fix to its nearest epoch, i.e. bounds an estimator without latency).
void set_camera_latency(TrialInputs& inputs, double latency_s);

/// The default IMU spec file (rig/tiptrack/data/imu_specs/3dm-gx1.yaml).
std::string default_imu_spec_path();

}  // namespace tiptrack::trial
