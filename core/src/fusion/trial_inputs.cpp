#include "tiptrack/fusion/trial_inputs.hpp"

#include "tiptrack/common/rotation.hpp"
#include "tiptrack/fusion/chi_square.hpp"
#include "tiptrack/fusion/imu_bandwidth_compensator.hpp"
#include "tiptrack/imu/imu_parameters.hpp"
#include "tiptrack/sim/imu_synthesizer.hpp"
#include "tiptrack/sim/trajectory.hpp"
#include "tiptrack/vision/detect_frame_set.hpp"
#include "tiptrack/vision/render_tool_motion.hpp"
#include "tiptrack/vision/thesis_rig.hpp"
#include "tiptrack/vision/triangulation.hpp"

#include <Eigen/Eigenvalues>

#include <cmath>
#include <random>
#include <stdexcept>
#include <string>

namespace tiptrack::trial {

namespace {

constexpr double kThesisDetectorSigmaPx = 0.4;  // docs/detection.md: 0.37 px RMS on the thesis rig
constexpr double kFixConsistencyProbability = 0.999;

/// Occluder over the whole image of a camera.
vision::ImageOccluder full_frame_occluder(const CameraModel& model) {
  const double w = model.intrinsics().width, h = model.intrinsics().height;
  vision::ImageOccluder occluder;
  occluder.polygon = {Vec2(-2.0, -2.0), Vec2(w + 2.0, -2.0), Vec2(w + 2.0, h + 2.0), Vec2(-2.0, h + 2.0)};
  return occluder;
}

double pixel_sigma(const vision::MarkerDetection& d, const SimTrialOptions& o) {
  double sigma = o.detector == vision::DetectorKind::kThesis ? kThesisDetectorSigmaPx : o.min_pixel_sigma_px;
  if (d.covariance.allFinite()) {
    const double largest = Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(d.covariance).eigenvalues().maxCoeff();
    if (largest > 0.0) sigma = std::max(sigma, std::sqrt(largest));
  }
  return sigma;
}

/// Triangulates marker `marker` of a frame set; false if fewer than two cameras found it or it failed.
bool triangulate_marker(const CameraRig& rig, const std::vector<std::vector<vision::MarkerDetection>>& results,
                        std::size_t marker, const SimTrialOptions& o, PixelObservation* observations,
                        TriangulationResult* out) {
  int count = 0;
  for (std::size_t c = 0; c < results.size() && count < kMaxTriangulationViews; ++c) {
    const vision::MarkerDetection& d = results[c][marker];
    if (!d.found() || !d.pixel.allFinite()) continue;
    observations[count++] = PixelObservation{static_cast<int>(c), d.pixel, pixel_sigma(d, o)};
  }
  if (count < 2) return false;
  *out = triangulate_robust(rig, observations, count);
  if (!(out->ok && out->used >= 2 && out->covariance.allFinite())) return false;
  // Consistency of the fix with its own pixel noise: Σ (r_i/σ_i)² over the used cameras is χ² with 2n − 3
  // degrees of freedom; a fix beyond the 0.999 quantile has a biased pixel (a marker partly merged with the
  // other, which the pair consensus cannot see with two views or sub-pixel biases) and is not sent.
  const int dof = 2 * out->used - 3;
  if (dof >= 1) {
    double chi2 = 0.0;
    for (int i = 0; i < count; ++i) {
      const int c = observations[i].camera;
      if (!out->inlier[c]) continue;
      const double r = out->reprojection_px[c] / observations[i].sigma_px;
      chi2 += r * r;
    }
    if (chi2 > fusion::chi_square_quantile(kFixConsistencyProbability, dof)) return false;
  }
  return true;
}

std::int64_t delivery_epoch(double t_s, const SimTrialOptions& o) {
  return static_cast<std::int64_t>(std::ceil((t_s + o.camera_latency_s) * o.imu_rate_hz - 1e-9));
}

}  // namespace

void set_camera_latency(TrialInputs& inputs, double latency_s) {
  if (!(latency_s >= 0.0) || latency_s > 1.0) {
    throw std::invalid_argument("camera latency must be in [0, 1] s (got " + std::to_string(latency_s) + ")");
  }
  inputs.options.camera_latency_s = latency_s;
  for (std::size_t i = 0; i < inputs.tips.size(); ++i) {
    inputs.tip_delivery_epoch[i] = delivery_epoch(ns_to_seconds(inputs.tips[i].t_ns), inputs.options);
  }
  for (std::size_t i = 0; i < inputs.shafts.size(); ++i) {
    inputs.shaft_delivery_epoch[i] = delivery_epoch(ns_to_seconds(inputs.shafts[i].t_ns), inputs.options);
  }
}

std::string default_imu_spec_path() { return std::string(TIPTRACK_DATA_DIR) + "/imu_specs/3dm-gx1.yaml"; }

TrialInputs make_trial_inputs(const SimTrialOptions& options, const TrialProgress& progress) {
  TrialInputs in;
  in.options = options;
  in.rig = thesis_rig();
  options.validate(in.rig.size());
  in.spec = imu::load_imu_spec(options.imu_spec_path.empty() ? default_imu_spec_path() : options.imu_spec_path);
  if (std::abs(in.spec.sample_rate_hz - options.imu_rate_hz) > 1e-9) {
    throw std::invalid_argument("SimTrialOptions.imu_rate_hz must equal the IMU spec's sample rate " +
                                std::to_string(in.spec.sample_rate_hz) + " Hz (got " +
                                std::to_string(options.imu_rate_hz) + ")");
  }
  const std::uint64_t s = options.seed;

  // 1. Trajectory in the rig's workspace.
  sim::TrajectoryOptions trajectory_options;
  trajectory_options.duration_s = options.duration_s + 1.0;
  trajectory_options.seed = s;
  trajectory_options.tip_offset_b = options.lever_arm_b;
  trajectory_options.origin_n = in.rig.T_nav_world() * thesis_workspace_centre();
  const auto trajectory =
      std::shared_ptr<const sim::Trajectory>(sim::make_trajectory(options.trajectory, trajectory_options));

  // 2. IMU: exact increments, the unit's measurements, the station's calibration.
  sim::SynthesisConfig synthesis;
  synthesis.rate_hz = options.imu_rate_hz;
  synthesis.tip_offset_b = options.lever_arm_b;
  synthesis.jitter_sigma_s = in.spec.sample_jitter_sigma_s;
  synthesis.seed = s + 303;
  const sim::ImuSynthesizer synthesizer(trajectory, synthesis);
  const imu::ImuParameters parameters = imu::draw_imu_parameters(in.spec, s + 101);
  in.model = std::make_shared<imu::ImuErrorModel>(in.spec, parameters, imu::ErrorSwitches::all_on(), s + 202);
  fusion::ImuBandwidthCompensator compensator =
      options.compensate_bandwidth ? fusion::ImuBandwidthCompensator(in.spec) : fusion::ImuBandwidthCompensator();
  const auto epochs = static_cast<std::int64_t>(std::llround(options.duration_s * options.imu_rate_hz));
  in.increments.reserve(static_cast<std::size_t>(epochs));
  in.exact.reserve(static_cast<std::size_t>(epochs));
  in.imu_truth.reserve(static_cast<std::size_t>(epochs + 1));
  in.tip_truth.reserve(static_cast<std::size_t>(epochs + 1));
  in.imu_truth.push_back(synthesizer.imu_truth(0.0));
  in.tip_truth.push_back(synthesizer.tip_truth(0.0));
  for (std::int64_t k = 1; k <= epochs; ++k) {
    const ImuIncrement exact = synthesizer.increment(k);
    const ImuIncrement measured = in.model->measure(exact, in.spec.reference_temperature_c);
    const ImuIncrement compensated = compensator.compensate(measured);
    ImuIncrement calibrated = in.model->correct(compensated, in.model->sensor_temperature_rate());
    calibrated.delta_theta *= 1.0 + options.gyro_calibration_scale_error;
    calibrated.delta_velocity *= 1.0 + options.accel_calibration_scale_error;
    in.increments.push_back(calibrated);
    in.exact.push_back(exact);
    const double t = synthesizer.sample_time(k);
    in.imu_truth.push_back(synthesizer.imu_truth(t));
    in.tip_truth.push_back(synthesizer.tip_truth(t));
  }

  // Initial state: the reference holder, truth plus an error drawn from the sigmas the filters are given.
  std::mt19937_64 rng(s + 505);
  std::normal_distribution<double> normal(0.0, 1.0);
  auto draw = [&](double sigma) { return Vec3(sigma * normal(rng), sigma * normal(rng), sigma * normal(rng)); };
  const KinematicState& imu0 = in.imu_truth[0];
  const KinematicState& tip0 = in.tip_truth[0];
  in.initial.t_ns = 0;
  in.initial.position_sigma_m = options.initial_position_sigma_m;
  in.initial.velocity_sigma_m_s = options.initial_velocity_sigma_m_s;
  in.initial.attitude_sigma_rad = options.initial_attitude_sigma_rad;
  in.initial.q_nb = quat_from_rotvec(-draw(options.initial_attitude_sigma_rad)) * imu0.q_nb;  // q_true = exp(φ) q̂
  in.initial.tip_position_n = tip0.position + draw(options.initial_position_sigma_m);
  in.initial.tip_velocity_n = tip0.velocity + draw(options.initial_velocity_sigma_m_s);
  in.initial.omega_b = imu0.omega_b;

  // 3–5. Frames: render every camera, detect, triangulate.
  const Eigen::Isometry3d& T_nav_world = in.rig.T_nav_world();
  const Eigen::Isometry3d T_world_nav = T_nav_world.inverse();
  const Mat3 R_nav_world = T_nav_world.linear();
  vision::RenderScene scene;
  scene.tool = vision::ToolModel::ir_pen();
  scene.T_world_tool = vision::trajectory_motion(trajectory, T_world_nav);
  std::vector<vision::RenderScene> occluded_scenes(in.rig.size(), scene);
  for (std::size_t c = 0; c < in.rig.size(); ++c) {
    occluded_scenes[c].occluders.push_back(full_frame_occluder(in.rig.camera(c).model));
  }
  vision::RenderOptions render = options.render;
  render.seed = s + 404;
  vision::FrameRenderer renderer(render);
  vision::TrackerOptions tracker_base;
  tracker_base.subpixel.electrons_per_dn = render.sensor.electrons_per_dn;
  const std::size_t markers = scene.tool.markers.size() >= 2 && options.shaft_direction ? 2 : 1;
  vision::FrameSetTracker tracker(in.rig.size(), vision::ranked_marker_options(options.detector, markers, tracker_base),
                                  vision::FrameSetOptions::for_frame_rate(options.camera_fps));
  std::vector<cv::Mat> images(in.rig.size());

  const double frame_period = 1.0 / options.camera_fps;
  const int frame_sets = static_cast<int>(std::floor((options.duration_s - options.camera_phase_s) * options.camera_fps)) + 1;
  in.vision.tips_found_per_camera.assign(in.rig.size(), 0);
  in.tips.reserve(static_cast<std::size_t>(frame_sets));
  in.shafts.reserve(static_cast<std::size_t>(frame_sets));
  PixelObservation observations[kMaxTriangulationViews];
  double error_sum2 = 0.0, nees_sum = 0.0, used_sum = 0.0;
  for (int f = 0; f < frame_sets; ++f) {
    const double t = f * frame_period + options.camera_phase_s;
    if (t > options.duration_s) break;
    for (std::size_t c = 0; c < in.rig.size(); ++c) {
      bool occluded = false;
      for (const CameraOcclusion& o : options.occlusions) occluded = occluded || o.covers(static_cast<int>(c), t);
      const RigCamera& camera = in.rig.camera(c);
      const vision::RenderTruth& truth = renderer.render(camera.model, camera.T_world_cam,
                                                         occluded ? occluded_scenes[c] : scene, t,
                                                         static_cast<std::uint64_t>(f), static_cast<int>(c), images[c]);
      if (f == 0) {  // the reference holder: the first frame's pixels are known (thesis §3.3.4)
        for (std::size_t m = 0; m < markers; ++m) {
          if (!occluded && truth.markers[m].in_image) tracker.start(c, m, truth.markers[m].pixel);
        }
      }
    }
    const auto& results = tracker.track(images);
    for (std::size_t c = 0; c < in.rig.size(); ++c) in.vision.tips_found_per_camera[c] += results[c][0].found() ? 1 : 0;
    ++in.vision.frame_sets;
    TriangulationResult tip_fix;
    if (!triangulate_marker(in.rig, results, 0, options, observations, &tip_fix)) {
      if (progress) progress(static_cast<double>(f + 1) / frame_sets);
      continue;
    }
    fusion::TipPositionMeasurement tip;
    tip.t_ns = seconds_to_ns(t);
    tip.position_n = T_nav_world * tip_fix.point_world;
    tip.covariance = R_nav_world * tip_fix.covariance * R_nav_world.transpose();
    in.tips.push_back(tip);
    in.tip_delivery_epoch.push_back(delivery_epoch(t, options));
    ++in.vision.tip_fixes;
    used_sum += tip_fix.used;
    const Vec3 truth_tip = synthesizer.tip_truth(t).position;
    const Vec3 error = tip.position_n - truth_tip;
    error_sum2 += error.squaredNorm();
    in.vision.fix_error_max_m = std::max(in.vision.fix_error_max_m, error.norm());
    nees_sum += error.dot(tip.covariance.ldlt().solve(error));

    TriangulationResult shaft_fix;
    if (markers >= 2 && triangulate_marker(in.rig, results, 1, options, observations, &shaft_fix)) {
      const Vec3 shaft_n = T_nav_world * shaft_fix.point_world;
      const Vec3 axis = shaft_n - tip.position_n;
      const double length = axis.norm();
      if (length > 0.02) {
        const Vec3 d = axis / length;
        const Mat3 perpendicular = Mat3::Identity() - d * d.transpose();
        const Mat3 sum = tip.covariance + R_nav_world * shaft_fix.covariance * R_nav_world.transpose();
        fusion::ShaftDirectionMeasurement shaft;
        shaft.t_ns = tip.t_ns;
        shaft.direction_n = d;
        shaft.covariance = perpendicular * sum * perpendicular / (length * length);
        in.shafts.push_back(shaft);
        in.shaft_delivery_epoch.push_back(delivery_epoch(t, options));
        ++in.vision.shaft_fixes;
      }
    }
    if (progress) progress(static_cast<double>(f + 1) / frame_sets);
  }
  if (in.vision.tip_fixes > 0) {
    in.vision.fix_error_rms_m = std::sqrt(error_sum2 / in.vision.tip_fixes);
    in.vision.fix_nees_mean = nees_sum / in.vision.tip_fixes;
    in.vision.mean_cameras_used = used_sum / in.vision.tip_fixes;
  }
  return in;
}

}  // namespace tiptrack::trial
