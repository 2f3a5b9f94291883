#include "tiptrack/vision/calib_rig_accuracy.hpp"

#include "tiptrack/vision/triangulation.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <stdexcept>

namespace tiptrack::vision {
namespace {

struct ErrorAccumulator {
  int points = 0;
  double sum_sq = 0.0, max = 0.0, predicted_sum = 0.0;
  Vec3 axis_sq = Vec3::Zero();

  void add(const Vec3& error_nav, double predicted_variance) {
    ++points;
    sum_sq += error_nav.squaredNorm();
    axis_sq += error_nav.cwiseAbs2();
    max = std::max(max, error_nav.norm());
    predicted_sum += predicted_variance;
  }
  TriangulatedCornerErrors result() const {
    TriangulatedCornerErrors r;
    r.points = points;
    if (points == 0) return r;
    r.rms_m = std::sqrt(sum_sq / points);
    r.rms_axis_m = (axis_sq / points).cwiseSqrt();
    r.max_m = max;
    r.predicted_rms_m = std::sqrt(predicted_sum / points);
    return r;
  }
};

}  // namespace

RigAccuracy assess_rig_calibration(const CameraRig& truth, const CameraRig& estimate, const BundleResult& bundle,
                                   const BoardWave& wave, const std::vector<BoardObservation>& held_out,
                                   double sigma_px) {
  if (truth.size() != estimate.size() || bundle.cameras.size() != truth.size())
    throw std::invalid_argument("assess_rig_calibration: truth, estimate and bundle differ in camera count");
  if (truth.size() > static_cast<std::size_t>(kMaxTriangulationViews))
    throw std::invalid_argument("assess_rig_calibration: more cameras than triangulation supports");
  RigAccuracy accuracy;
  const Eigen::Isometry3d& T_nav_truth = truth.T_nav_world();
  const Eigen::Isometry3d& T_nav_estimate = estimate.T_nav_world();
  for (std::size_t c = 0; c < truth.size(); ++c) {
    const CameraIntrinsics& t = truth.camera(c).model.intrinsics();
    const CameraIntrinsics& e = estimate.camera(c).model.intrinsics();
    const IntrinsicSigma& sigma = bundle.intrinsic_sigma[c];
    CameraAccuracy a;
    a.name = truth.camera(c).name;
    a.fx_error_px = e.fx - t.fx;
    a.fy_error_px = e.fy - t.fy;
    a.cx_error_px = e.cx - t.cx;
    a.cy_error_px = e.cy - t.cy;
    a.fx_error_rel = a.fx_error_px / t.fx;
    a.fy_error_rel = a.fy_error_px / t.fy;
    a.fx_sigma_px = sigma(0);
    a.fy_sigma_px = sigma(1);
    a.cx_sigma_px = sigma(2);
    a.cy_sigma_px = sigma(3);
    a.centre_error_nav_m = T_nav_estimate * estimate.camera(c).centre() - T_nav_truth * truth.camera(c).centre();
    a.centre_error_world_m = T_nav_estimate.linear().transpose() * a.centre_error_nav_m;
    a.centre_sigma_world_m = bundle.pose_sigma[c].tail<3>();
    const Mat3 R_truth = T_nav_truth.linear() * truth.camera(c).T_world_cam.linear();
    const Mat3 R_estimate = T_nav_estimate.linear() * estimate.camera(c).T_world_cam.linear();
    a.rotation_error_rad = Eigen::AngleAxisd(R_estimate.transpose() * R_truth).angle();
    accuracy.worst_focal_rel = std::max({accuracy.worst_focal_rel, std::abs(a.fx_error_rel), std::abs(a.fy_error_rel)});
    accuracy.worst_centre_m = std::max(accuracy.worst_centre_m, a.centre_error_m());
    accuracy.cameras.push_back(a);
  }

  // Held-out corners: group the observations by view.
  std::map<int, std::vector<const BoardObservation*>> by_view;
  for (const BoardObservation& obs : held_out) {
    if (obs.view < wave.calibration_view_count || obs.view >= wave.view_count())
      throw std::invalid_argument("assess_rig_calibration: view " + std::to_string(obs.view) + " is not held out");
    if (obs.camera < 0 || obs.camera >= static_cast<int>(truth.size()))
      throw std::invalid_argument("assess_rig_calibration: camera index out of range");
    for (const BoardObservation* other : by_view[obs.view])
      if (other->camera == obs.camera)
        throw std::invalid_argument("assess_rig_calibration: camera " + std::to_string(obs.camera) +
                                    " has two observations of held-out view " + std::to_string(obs.view));
    by_view[obs.view].push_back(&obs);
  }
  const ObjectPoints corners = wave.board.inner_corners().object_points();
  ErrorAccumulator measured, calibration, floor;
  std::vector<ErrorAccumulator> by_count(truth.size() + 1);
  std::vector<PixelObservation> observed, exact;
  for (const auto& [view, list] : by_view) {
    if (list.size() < 2) continue;
    const Eigen::Isometry3d& T_world_board = wave.T_world_board[static_cast<std::size_t>(view)];
    for (Eigen::Index k = 0; k < corners.rows(); ++k) {
      const Vec3 point_world = T_world_board * Vec3(corners.row(k).transpose());
      const Vec3 point_nav = T_nav_truth * point_world;
      observed.clear();
      exact.clear();
      for (const BoardObservation* obs : list) {
        observed.push_back({obs->camera, obs->corners.row(k).transpose(), sigma_px});
        exact.push_back({obs->camera, truth.project(static_cast<std::size_t>(obs->camera), point_world), sigma_px});
      }
      const TriangulationResult m = triangulate_nview(estimate, observed);
      const TriangulationResult c = triangulate_nview(estimate, exact);
      const TriangulationResult f = triangulate_nview(truth, observed);
      if (!(m.ok && c.ok && f.ok)) continue;
      measured.add(T_nav_estimate * m.point_world - point_nav, m.covariance.trace());
      by_count[list.size()].add(T_nav_estimate * m.point_world - point_nav, m.covariance.trace());
      calibration.add(T_nav_estimate * c.point_world - point_nav, c.covariance.trace());
      floor.add(T_nav_truth * f.point_world - point_nav, f.covariance.trace());
    }
  }
  accuracy.held_out = measured.result();
  accuracy.held_out_calibration = calibration.result();
  accuracy.held_out_noise_floor = floor.result();
  for (const ErrorAccumulator& accumulator : by_count) accuracy.held_out_by_camera_count.push_back(accumulator.result());
  return accuracy;
}

WaveCalibration calibrate_and_assess(const CameraRig& truth, const BoardWave& wave,
                                     const std::vector<BoardObservation>& observations, RigCalibrationOptions options,
                                     double sigma_px) {
  std::vector<BoardObservation> calibration_observations, held_out;
  split_observations(observations, wave, &calibration_observations, &held_out);
  std::vector<ImageSize> sizes;
  std::vector<std::string> names;
  for (const RigCamera& camera : truth.cameras()) {
    sizes.push_back({camera.model.intrinsics().width, camera.model.intrinsics().height});
    names.push_back(camera.name);
  }
  options.reference_view = wave.registration_view;
  WaveCalibration result;
  result.calibration = calibrate_rig(wave.board.inner_corners(), sizes, wave.calibration_view_count,
                                     calibration_observations, options);
  const Eigen::Isometry3d T_nav_world =
      truth.T_nav_world() * wave.T_world_board[static_cast<std::size_t>(wave.registration_view)];
  result.estimate = to_camera_rig(result.calibration.bundle, names, T_nav_world);
  result.accuracy = assess_rig_calibration(truth, result.estimate, result.calibration.bundle, wave, held_out, sigma_px);
  return result;
}

}  // namespace tiptrack::vision
