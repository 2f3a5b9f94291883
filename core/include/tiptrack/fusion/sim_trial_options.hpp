#pragma once
// Settings of the simulated trial (`tiptrack sim-trial`): which rig, motion,
// camera rate, detector and filter, how long, which seed, and which cameras are occluded when.
// SI units; camera indices 0-based here (the CLI spells camera 1 as "cam1").
#include "tiptrack/common/types.hpp"
#include "tiptrack/vision/detect_tracker.hpp"
#include "tiptrack/vision/render_frame.hpp"

#include <cstdint>
#include <string>
#include <vector>

namespace tiptrack::trial {

/// Camera `camera` sees nothing in [start_s, end_s): its frames are rendered with an occluder over the whole
/// image (a hand in front of the lens), so that detection fails for real.
struct CameraOcclusion {
  int camera = 0;
  double start_s = 0.0;
  double end_s = 0.0;
  bool covers(int camera_index, double t_s) const {
    return camera_index == camera && t_s >= start_s && t_s < end_s;
  }
};

struct SimTrialOptions {
  std::string rig = "thesis";            ///< camera rig preset (only "thesis" so far)
  std::string trajectory = "hand-3d";    ///< planar-path or hand-3d (any core/sim name is accepted)
  std::string filter = "eskf";           ///< a TipFilterFactory name
  double duration_s = 60.0;
  double camera_fps = 16.0;
  double imu_rate_hz = 100.0;            ///< must equal the spec's sample rate
  std::uint64_t seed = 1;
  std::string imu_spec_path;             ///< YAML of the IMU (default: <data>/imu_specs/3dm-gx1.yaml)
  Vec3 lever_arm_b = Vec3(0.0, 0.0, 0.15);
  std::vector<CameraOcclusion> occlusions;
  /// Sub-pixel for every filter by default (the filters are compared on the same measurements); kThesis
  /// runs the thesis' detection pipeline (§3.3.4) instead.
  vision::DetectorKind detector = vision::DetectorKind::kSubpixel;
  /// Frame k is exposed around t = k / camera_fps + camera_phase_s (off the IMU grid on purpose).
  double camera_phase_s = 0.0037;
  /// A frame set's fix reaches the filter this long after its mid-exposure. 30 ms for cameras of the thesis'
  /// class (Table 1, 2:1 interlaced NTSC): the second half of the 1/60 s exposure (8.3 ms), one field's
  /// readout (16.7 ms), then the grabber's transfer, detection and triangulation (≈ 5 ms). The filter applies
  /// a fix at the first IMU epoch at or after its arrival, so the effective delay is 30–40 ms.
  double camera_latency_s = 0.03;
  /// Floor of the per-camera, per-axis pixel σ given to triangulation (the detector's own covariance counts
  /// shot and read noise only; the floor covers the rest of the centroid error: blur, defocus, sampling).
  /// 0.03 px: the sub-pixel detector's 0.047 px RMS radial error on rendered thesis-rig frames
  /// (docs/detection.md) is 0.033 px per axis. (0.05 px made the fixes' NEES 1.1 instead of 3: R 2.7× too big.)
  double min_pixel_sigma_px = 0.03;
  /// Render options of every camera (seed overwritten per trial).
  vision::RenderOptions render;
  bool shaft_direction = true;           ///< also triangulate the shaft marker and send the tool axis
  double initial_position_sigma_m = 0.3e-3;  ///< the reference holder's placement (thesis §1.3)
  double initial_velocity_sigma_m_s = 1e-3;
  double initial_attitude_sigma_rad = 2e-3;
  bool compensate_bandwidth = true;      ///< invert the IMU's known low-pass (fusion/imu_bandwidth_compensator.hpp)
  /// A corrupted calibration: the scale error that the station's IMU calibration leaves in each triad, as a
  /// fraction (0.01: every calibrated gyro (accelerometer) gain 1 % high). The filters then get the calibrated
  /// increments × (1 + error); the default 0 is a correct calibration. In (−0.5, 0.5).
  double gyro_calibration_scale_error = 0.0;
  double accel_calibration_scale_error = 0.0;

  /// Throws std::invalid_argument naming the field and the value.
  void validate(std::size_t camera_count = 4) const;
};

}  // namespace tiptrack::trial
