#include "tiptrack/vision/calib_single.hpp"

#include "calib_opencv_convert.hpp"

#include <cmath>
#include <stdexcept>

namespace tiptrack::vision {

SingleCalibration calibrate_single_camera(const std::vector<ImagePoints>& views, const ChessboardSpec& board,
                                          int width, int height, const SingleCalibrationOptions& options) {
  board.validate();
  if (views.size() < 3) throw std::invalid_argument("single-camera calibration needs at least 3 board views");
  if (width <= 0 || height <= 0) throw std::invalid_argument("image size must be positive");
  const std::vector<cv::Point3f> board_points = detail::to_cv_points(board.object_points());
  std::vector<std::vector<cv::Point3f>> object_points;
  std::vector<std::vector<cv::Point2f>> image_points;
  for (const ImagePoints& view : views) {
    if (view.rows() != board.corner_count())
      throw std::invalid_argument("a view has " + std::to_string(view.rows()) + " corners, the board has " +
                                  std::to_string(board.corner_count()));
    object_points.push_back(board_points);
    image_points.push_back(detail::to_cv_points(view));
  }
  int flags = 0;
  if (options.fix_k3) flags |= cv::CALIB_FIX_K3;
  if (options.fix_aspect_ratio) flags |= cv::CALIB_FIX_ASPECT_RATIO;
  if (options.zero_tangential) flags |= cv::CALIB_ZERO_TANGENT_DIST;
  cv::Mat K = cv::Mat::eye(3, 3, CV_64F);
  cv::Mat D = cv::Mat::zeros(1, 5, CV_64F);
  std::vector<cv::Mat> rvecs, tvecs;
  cv::Mat std_intrinsics, std_extrinsics, per_view_errors;
  SingleCalibration result;
  result.width = width;
  result.height = height;
  result.rms_px = cv::calibrateCamera(object_points, image_points, cv::Size(width, height), K, D, rvecs, tvecs,
                                      std_intrinsics, std_extrinsics, per_view_errors, flags,
                                      cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-12));
  result.K = detail::matrix3_from_cv(K);
  for (int k = 0; k < 5; ++k) result.D(k) = D.at<double>(k);
  // OpenCV orders the σ as fx, fy, cx, cy, k1, k2, p1, p2, k3, ... — the first 9 are ours.
  for (int k = 0; k < 9 && k < std_intrinsics.rows; ++k) result.sigma(k) = std_intrinsics.at<double>(k);
  for (std::size_t v = 0; v < views.size(); ++v) {
    result.view_rms_px.push_back(per_view_errors.at<double>(static_cast<int>(v)));
    result.T_cam_board.push_back(detail::pose_from_rvec_tvec(rvecs[v], tvecs[v]));
  }
  return result;
}

Eigen::Isometry3d estimate_board_pose(const ImagePoints& corners, const ChessboardSpec& board, const Eigen::Matrix3d& K,
                                      const Distortion5& D, double* rms_px) {
  board.validate();
  if (corners.rows() != board.corner_count())
    throw std::invalid_argument("a view has " + std::to_string(corners.rows()) + " corners, the board has " +
                                std::to_string(board.corner_count()));
  const std::vector<cv::Point3f> object = detail::to_cv_points(board.object_points());
  const std::vector<cv::Point2f> image = detail::to_cv_points(corners);
  const cv::Mat camera_matrix = detail::to_cv(K), distortion = detail::to_cv(D);
  cv::Mat rvec, tvec;
  cv::solvePnP(object, image, camera_matrix, distortion, rvec, tvec, false, cv::SOLVEPNP_ITERATIVE);
  if (rms_px) {
    std::vector<cv::Point2f> projected;
    cv::projectPoints(object, rvec, tvec, camera_matrix, distortion, projected);
    double sum = 0.0;
    for (std::size_t k = 0; k < image.size(); ++k) {
      const cv::Point2f d = projected[k] - image[k];
      sum += static_cast<double>(d.x) * d.x + static_cast<double>(d.y) * d.y;
    }
    *rms_px = std::sqrt(sum / static_cast<double>(image.size()));
  }
  return detail::pose_from_rvec_tvec(rvec, tvec);
}

}  // namespace tiptrack::vision
