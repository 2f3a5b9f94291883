#include "tiptrack/vision/calib_bundle.hpp"

#include "tiptrack/vision/calib_projection.hpp"

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <stdexcept>

namespace tiptrack::vision {
namespace {

using Block6 = std::array<double, 6>;

Block6 block_from_pose(const Eigen::Isometry3d& pose) {
  const Eigen::AngleAxisd angle_axis(pose.linear());
  const Eigen::Vector3d rotvec = angle_axis.angle() * angle_axis.axis();
  return {rotvec.x(), rotvec.y(), rotvec.z(), pose.translation().x(), pose.translation().y(),
          pose.translation().z()};
}

Eigen::Isometry3d pose_from_block(const Block6& block) {
  const Eigen::Vector3d rotvec(block[0], block[1], block[2]);
  const double angle = rotvec.norm();
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  if (angle > 0.0) pose.linear() = Eigen::AngleAxisd(angle, rotvec / angle).toRotationMatrix();
  pose.translation() << block[3], block[4], block[5];
  return pose;
}

/// Residual of one board corner in one camera (see calib_bundle.hpp for the model).
struct CornerReprojection {
  CornerReprojection(const Eigen::Vector3d& board_point, const Eigen::Vector2d& observed)
      : board_point_(board_point), observed_(observed) {}

  template <typename T>
  bool operator()(const T* intrinsics, const T* camera, const T* board, T* residual) const {
    const T point_board[3] = {T(board_point_.x()), T(board_point_.y()), T(board_point_.z())};
    T point_world[3];
    ceres::AngleAxisRotatePoint(board, point_board, point_world);
    for (int i = 0; i < 3; ++i) point_world[i] += board[3 + i];
    // X_c = R_world_cam^T (X_w − C): rotate by the negated rotation vector.
    const T relative[3] = {point_world[0] - camera[3], point_world[1] - camera[4], point_world[2] - camera[5]};
    const T inverse_rotation[3] = {-camera[0], -camera[1], -camera[2]};
    T point_cam[3];
    ceres::AngleAxisRotatePoint(inverse_rotation, relative, point_cam);
    T pixel[2];
    project_opencv(intrinsics, point_cam, pixel);
    residual[0] = pixel[0] - T(observed_.x());
    residual[1] = pixel[1] - T(observed_.y());
    return true;
  }

  Eigen::Vector3d board_point_;
  Eigen::Vector2d observed_;
};

std::array<double, kIntrinsicBlockSize> intrinsic_block(const RigCameraEstimate& camera) {
  return {camera.K(0, 0), camera.K(1, 1), camera.K(0, 2), camera.K(1, 2), camera.D(0),
          camera.D(1),    camera.D(2),    camera.D(3),    camera.D(4)};
}

}  // namespace

int choose_reference_view(const std::vector<SingleCalibration>& singles,
                          const std::vector<std::vector<int>>& view_of, int view_count) {
  if (singles.size() != view_of.size()) throw std::invalid_argument("singles and view_of differ in length");
  std::vector<int> seen(static_cast<std::size_t>(view_count), 0);
  std::vector<double> worst(static_cast<std::size_t>(view_count), 0.0);
  for (std::size_t c = 0; c < singles.size(); ++c)
    for (std::size_t i = 0; i < view_of[c].size(); ++i) {
      const int v = view_of[c][i];
      if (v < 0 || v >= view_count) throw std::invalid_argument("view index out of range");
      ++seen[static_cast<std::size_t>(v)];
      worst[static_cast<std::size_t>(v)] = std::max(worst[static_cast<std::size_t>(v)], singles[c].view_rms_px[i]);
    }
  int best = -1;
  for (int v = 0; v < view_count; ++v)
    if (seen[static_cast<std::size_t>(v)] == static_cast<int>(singles.size()) &&
        (best < 0 || worst[static_cast<std::size_t>(v)] < worst[static_cast<std::size_t>(best)]))
      best = v;
  return best;
}

RigInitialGuess initial_rig_from_single(const std::vector<SingleCalibration>& singles,
                                        const std::vector<std::vector<int>>& view_of, int reference_view,
                                        int view_count) {
  if (singles.size() != view_of.size()) throw std::invalid_argument("singles and view_of differ in length");
  RigInitialGuess guess;
  guess.T_world_board.assign(static_cast<std::size_t>(view_count), Eigen::Isometry3d::Identity());
  std::vector<bool> board_set(static_cast<std::size_t>(view_count), false);
  for (std::size_t c = 0; c < singles.size(); ++c) {
    const auto& views = view_of[c];
    const auto ref = std::find(views.begin(), views.end(), reference_view);
    if (ref == views.end())
      throw std::invalid_argument("camera " + std::to_string(c) + " did not see the reference board view " +
                                  std::to_string(reference_view));
    RigCameraEstimate camera;
    camera.K = singles[c].K;
    camera.D = singles[c].D;
    camera.width = singles[c].width;
    camera.height = singles[c].height;
    // World ≡ reference board frame: T_world_cam = T_board_ref_cam = (T_cam_board_ref)⁻¹ (thesis §3.1.5).
    camera.T_world_cam = singles[c].T_cam_board[static_cast<std::size_t>(ref - views.begin())].inverse();
    for (std::size_t i = 0; i < views.size(); ++i) {
      const auto v = static_cast<std::size_t>(views[i]);
      if (!board_set[v]) {
        guess.T_world_board[v] = camera.T_world_cam * singles[c].T_cam_board[i];
        board_set[v] = true;
      }
    }
    guess.cameras.push_back(camera);
  }
  return guess;
}

BundleResult bundle_adjust_rig(const ChessboardSpec& board, const RigInitialGuess& initial,
                               const std::vector<BoardObservation>& observations, int reference_view,
                               const BundleOptions& options) {
  board.validate();
  const int camera_count = static_cast<int>(initial.cameras.size());
  const int view_count = static_cast<int>(initial.T_world_board.size());
  if (camera_count < 1) throw std::invalid_argument("bundle adjustment needs at least one camera");
  if (reference_view < 0 || reference_view >= view_count) throw std::invalid_argument("reference view out of range");
  const ObjectPoints board_points = board.object_points();

  std::vector<std::array<double, kIntrinsicBlockSize>> intrinsics;
  std::vector<Block6> cameras;
  for (const auto& camera : initial.cameras) {
    intrinsics.push_back(intrinsic_block(camera));
    cameras.push_back(block_from_pose(camera.T_world_cam));
  }
  std::vector<Block6> boards;
  for (const auto& pose : initial.T_world_board) boards.push_back(block_from_pose(pose));
  boards[static_cast<std::size_t>(reference_view)] = Block6{0, 0, 0, 0, 0, 0};  // the gauge: world ≡ this board

  ceres::Problem problem;
  std::vector<bool> board_used(static_cast<std::size_t>(view_count), false);
  std::vector<bool> camera_sees_reference(static_cast<std::size_t>(camera_count), false);
  int residual_count = 0;
  for (const BoardObservation& obs : observations) {
    if (obs.camera < 0 || obs.camera >= camera_count || obs.view < 0 || obs.view >= view_count)
      throw std::invalid_argument("observation camera or view index out of range");
    if (obs.corners.rows() != board.corner_count())
      throw std::invalid_argument("observation corner count differs from the board's");
    if (obs.view == reference_view) camera_sees_reference[static_cast<std::size_t>(obs.camera)] = true;
    board_used[static_cast<std::size_t>(obs.view)] = true;
    for (Eigen::Index k = 0; k < obs.corners.rows(); ++k) {
      auto* cost = new ceres::AutoDiffCostFunction<CornerReprojection, 2, kIntrinsicBlockSize, 6, 6>(
          new CornerReprojection(board_points.row(k).transpose(), obs.corners.row(k).transpose()));
      ceres::LossFunction* loss = options.huber_px > 0.0 ? new ceres::HuberLoss(options.huber_px) : nullptr;
      problem.AddResidualBlock(cost, loss, intrinsics[static_cast<std::size_t>(obs.camera)].data(),
                               cameras[static_cast<std::size_t>(obs.camera)].data(),
                               boards[static_cast<std::size_t>(obs.view)].data());
      residual_count += 2;
    }
  }
  for (int c = 0; c < camera_count; ++c)
    if (!camera_sees_reference[static_cast<std::size_t>(c)])
      throw std::invalid_argument("camera " + std::to_string(c) + " has no observation of the reference view " +
                                  std::to_string(reference_view) + " that defines the world frame");
  problem.SetParameterBlockConstant(boards[static_cast<std::size_t>(reference_view)].data());
  if (options.fix_k3)
    for (auto& block : intrinsics) problem.SetManifold(block.data(), new ceres::SubsetManifold(kIntrinsicBlockSize, {8}));

  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::SPARSE_SCHUR;
  solver_options.max_num_iterations = options.max_iterations;
  solver_options.function_tolerance = 1e-12;
  solver_options.parameter_tolerance = 1e-12;
  solver_options.gradient_tolerance = 1e-12;
  solver_options.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);

  BundleResult result;
  result.reference_view = reference_view;
  result.converged = summary.termination_type == ceres::CONVERGENCE;
  result.iterations = static_cast<int>(summary.iterations.size());
  result.report = summary.BriefReport();
  for (int c = 0; c < camera_count; ++c) {
    const auto& p = intrinsics[static_cast<std::size_t>(c)];
    RigCameraEstimate camera = initial.cameras[static_cast<std::size_t>(c)];
    camera.K << p[0], 0.0, p[2], 0.0, p[1], p[3], 0.0, 0.0, 1.0;
    camera.D << p[4], p[5], p[6], p[7], p[8];
    camera.T_world_cam = pose_from_block(cameras[static_cast<std::size_t>(c)]);
    result.cameras.push_back(camera);
  }
  for (const auto& block : boards) result.T_world_board.push_back(pose_from_block(block));

  // Residuals per view and per camera, unrobustified, OpenCV's RMS definition sqrt(Σ‖e‖² / corners).
  std::vector<double> camera_sum(static_cast<std::size_t>(camera_count), 0.0);
  std::vector<int> camera_corners(static_cast<std::size_t>(camera_count), 0);
  double total_sum = 0.0;
  for (const BoardObservation& obs : observations) {
    ViewResidual view{obs.camera, obs.view, 0.0, 0.0};
    double sum = 0.0;
    for (Eigen::Index k = 0; k < obs.corners.rows(); ++k) {
      const CornerReprojection functor(board_points.row(k).transpose(), obs.corners.row(k).transpose());
      double r[2];
      functor(intrinsics[static_cast<std::size_t>(obs.camera)].data(), cameras[static_cast<std::size_t>(obs.camera)].data(),
              boards[static_cast<std::size_t>(obs.view)].data(), r);
      const double sq = r[0] * r[0] + r[1] * r[1];
      sum += sq;
      view.max_px = std::max(view.max_px, std::sqrt(sq));
    }
    view.rms_px = std::sqrt(sum / static_cast<double>(obs.corners.rows()));
    camera_sum[static_cast<std::size_t>(obs.camera)] += sum;
    camera_corners[static_cast<std::size_t>(obs.camera)] += static_cast<int>(obs.corners.rows());
    total_sum += sum;
    result.view_residuals.push_back(view);
  }
  for (int c = 0; c < camera_count; ++c)
    result.camera_rms_px.push_back(camera_corners[static_cast<std::size_t>(c)] > 0
                                       ? std::sqrt(camera_sum[static_cast<std::size_t>(c)] /
                                                   camera_corners[static_cast<std::size_t>(c)])
                                       : 0.0);
  result.rms_px = std::sqrt(total_sum / std::max(1, residual_count / 2));

  const int free_parameters = problem.NumParameters() - 6 - (options.fix_k3 ? camera_count : 0);
  const int dof = residual_count - free_parameters;
  result.variance_factor = dof > 0 ? total_sum / dof : std::numeric_limits<double>::quiet_NaN();
  result.intrinsic_sigma.assign(static_cast<std::size_t>(camera_count), IntrinsicSigma::Zero());
  result.pose_sigma.assign(static_cast<std::size_t>(camera_count), PoseSigma::Zero());
  if (options.compute_covariance && dof > 0) {
    ceres::Covariance::Options covariance_options;
    covariance_options.algorithm_type = ceres::SPARSE_QR;  // the gauge is fixed, so JᵀJ is full rank
    covariance_options.null_space_rank = 0;
    ceres::Covariance covariance(covariance_options);
    std::vector<std::pair<const double*, const double*>> blocks;
    for (int c = 0; c < camera_count; ++c) {
      blocks.emplace_back(intrinsics[static_cast<std::size_t>(c)].data(), intrinsics[static_cast<std::size_t>(c)].data());
      blocks.emplace_back(cameras[static_cast<std::size_t>(c)].data(), cameras[static_cast<std::size_t>(c)].data());
    }
    if (covariance.Compute(blocks, &problem)) {
      result.covariance_ok = true;
      for (int c = 0; c < camera_count; ++c) {
        Eigen::Matrix<double, 9, 9, Eigen::RowMajor> intrinsic_cov;
        Eigen::Matrix<double, 6, 6, Eigen::RowMajor> pose_cov;
        covariance.GetCovarianceBlock(intrinsics[static_cast<std::size_t>(c)].data(),
                                      intrinsics[static_cast<std::size_t>(c)].data(), intrinsic_cov.data());
        covariance.GetCovarianceBlock(cameras[static_cast<std::size_t>(c)].data(), cameras[static_cast<std::size_t>(c)].data(),
                                      pose_cov.data());
        result.intrinsic_sigma[static_cast<std::size_t>(c)] =
            (intrinsic_cov.diagonal() * result.variance_factor).cwiseMax(0.0).cwiseSqrt();
        result.pose_sigma[static_cast<std::size_t>(c)] =
            (pose_cov.diagonal() * result.variance_factor).cwiseMax(0.0).cwiseSqrt();
      }
    }
  }
  return result;
}

}  // namespace tiptrack::vision
