#include "tiptrack/vision/calib_rig.hpp"

#include <algorithm>
#include <map>
#include <stdexcept>
#include <string>

namespace tiptrack::vision {

RigCalibration calibrate_rig(const ChessboardSpec& board, const std::vector<ImageSize>& sizes, int view_count,
                             const std::vector<BoardObservation>& observations, const RigCalibrationOptions& options) {
  board.validate();
  const int camera_count = static_cast<int>(sizes.size());
  if (camera_count < 1) throw std::invalid_argument("calibrate_rig: sizes must name at least one camera");
  if (view_count < 1) throw std::invalid_argument("calibrate_rig: view_count must be >= 1, got " + std::to_string(view_count));

  // Each camera's views in increasing order; repeated frames of a (camera, view) are averaged for Zhang.
  std::vector<std::map<int, ImagePoints>> sums(static_cast<std::size_t>(camera_count));
  std::vector<std::map<int, int>> frames(static_cast<std::size_t>(camera_count));
  for (const BoardObservation& obs : observations) {
    if (obs.camera < 0 || obs.camera >= camera_count)
      throw std::invalid_argument("calibrate_rig: observation camera " + std::to_string(obs.camera) + " out of range");
    if (obs.view < 0 || obs.view >= view_count)
      throw std::invalid_argument("calibrate_rig: observation view " + std::to_string(obs.view) + " out of range");
    if (obs.corners.rows() != board.corner_count())
      throw std::invalid_argument("calibrate_rig: an observation has " + std::to_string(obs.corners.rows()) +
                                  " corners, the board has " + std::to_string(board.corner_count()));
    const auto c = static_cast<std::size_t>(obs.camera);
    if (frames[c][obs.view]++ == 0)
      sums[c][obs.view] = obs.corners;
    else
      sums[c][obs.view] += obs.corners;
  }
  RigCalibration result;
  result.view_of.resize(static_cast<std::size_t>(camera_count));
  for (int c = 0; c < camera_count; ++c) {
    std::vector<ImagePoints> list;  // mean corners per view, increasing view order
    for (const auto& [view, sum] : sums[static_cast<std::size_t>(c)])
      list.push_back(sum / frames[static_cast<std::size_t>(c)][view]);
    if (list.size() < 3)
      throw std::invalid_argument("calibrate_rig: camera " + std::to_string(c) + " has " + std::to_string(list.size()) +
                                  " board views, at least 3 needed");
    // Zhang on an evenly spread subset, solvePnP for the other views.
    const std::size_t count = list.size();
    const std::size_t used = options.max_single_views > 0
                                 ? std::min(count, static_cast<std::size_t>(std::max(3, options.max_single_views)))
                                 : count;
    std::vector<bool> in_subset(count, false);
    for (std::size_t i = 0; i < used; ++i) in_subset[i * count / used] = true;
    std::vector<ImagePoints> subset;
    for (std::size_t i = 0; i < count; ++i)
      if (in_subset[i]) subset.push_back(list[i]);
    for (const auto& entry : sums[static_cast<std::size_t>(c)]) result.view_of[static_cast<std::size_t>(c)].push_back(entry.first);
    const ImageSize& size = sizes[static_cast<std::size_t>(c)];
    const SingleCalibration zhang = calibrate_single_camera(subset, board, size.width, size.height, options.single);
    SingleCalibration single = zhang;
    single.T_cam_board.clear();
    single.view_rms_px.clear();
    for (std::size_t i = 0, z = 0; i < count; ++i) {
      if (in_subset[i]) {
        single.T_cam_board.push_back(zhang.T_cam_board[z]);
        single.view_rms_px.push_back(zhang.view_rms_px[z]);
        ++z;
      } else {
        double rms = 0.0;
        single.T_cam_board.push_back(estimate_board_pose(list[i], board, zhang.K, zhang.D, &rms));
        single.view_rms_px.push_back(rms);
      }
    }
    result.singles.push_back(std::move(single));
  }

  result.reference_view = options.reference_view >= 0
                              ? options.reference_view
                              : choose_reference_view(result.singles, result.view_of, view_count);
  if (result.reference_view < 0)
    throw std::invalid_argument("calibrate_rig: no board view is seen by every camera; the world frame needs one "
                                "(thesis 3.1.5)");
  if (result.reference_view >= view_count)
    throw std::invalid_argument("calibrate_rig: reference_view " + std::to_string(result.reference_view) +
                                " out of range");
  const RigInitialGuess guess =
      initial_rig_from_single(result.singles, result.view_of, result.reference_view, view_count);
  if (options.average_repeated_frames) {
    std::vector<BoardObservation> averaged;
    for (int c = 0; c < camera_count; ++c)
      for (const auto& [view, sum] : sums[static_cast<std::size_t>(c)])
        averaged.push_back(BoardObservation{c, view, sum / frames[static_cast<std::size_t>(c)][view]});
    result.bundle = bundle_adjust_rig(board, guess, averaged, result.reference_view, options.bundle);
  } else {
    result.bundle = bundle_adjust_rig(board, guess, observations, result.reference_view, options.bundle);
  }
  return result;
}

CameraRig to_camera_rig(const BundleResult& bundle, const std::vector<std::string>& names,
                        const Eigen::Isometry3d& T_nav_world) {
  if (names.size() != bundle.cameras.size())
    throw std::invalid_argument("to_camera_rig: " + std::to_string(names.size()) + " names for " +
                                std::to_string(bundle.cameras.size()) + " cameras");
  std::vector<RigCamera> cameras;
  for (std::size_t c = 0; c < names.size(); ++c) {
    const RigCameraEstimate& estimate = bundle.cameras[c];
    const CameraIntrinsics intrinsics =
        CameraIntrinsics::from_opencv(estimate.K, estimate.D.data(), 5, estimate.width, estimate.height);
    cameras.push_back(RigCamera{names[c], CameraModel(intrinsics), estimate.T_world_cam});
  }
  return CameraRig(std::move(cameras), T_nav_world);
}

}  // namespace tiptrack::vision
