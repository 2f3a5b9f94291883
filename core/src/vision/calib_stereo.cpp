#include "tiptrack/vision/calib_stereo.hpp"

#include "calib_opencv_convert.hpp"

#include <cmath>
#include <stdexcept>

namespace tiptrack::vision {

double StereoCalibration::rotation_deg() const {
  return Eigen::AngleAxisd(T_right_left.linear()).angle() * 180.0 / M_PI;
}

StereoCalibration calibrate_stereo_pair(const std::vector<ImagePoints>& left_views,
                                        const std::vector<ImagePoints>& right_views, const ChessboardSpec& board,
                                        const SingleCalibration& left, const SingleCalibration& right) {
  board.validate();
  if (left_views.size() != right_views.size())
    throw std::invalid_argument("stereo calibration needs the same number of left and right views");
  if (left_views.empty()) throw std::invalid_argument("stereo calibration needs at least one common view");
  if (left.width != right.width || left.height != right.height)
    throw std::invalid_argument("stereo calibration needs both cameras at the same image size");
  const std::vector<cv::Point3f> board_points = detail::to_cv_points(board.object_points());
  std::vector<std::vector<cv::Point3f>> object_points(left_views.size(), board_points);
  std::vector<std::vector<cv::Point2f>> left_points, right_points;
  for (std::size_t v = 0; v < left_views.size(); ++v) {
    if (left_views[v].rows() != board.corner_count() || right_views[v].rows() != board.corner_count())
      throw std::invalid_argument("a stereo view does not have the board's corner count");
    left_points.push_back(detail::to_cv_points(left_views[v]));
    right_points.push_back(detail::to_cv_points(right_views[v]));
  }
  cv::Mat K1 = detail::to_cv(left.K), D1 = detail::to_cv(left.D);
  cv::Mat K2 = detail::to_cv(right.K), D2 = detail::to_cv(right.D);
  cv::Mat R, T, E, F;
  StereoCalibration result;
  result.view_count = static_cast<int>(left_views.size());
  result.rms_px = cv::stereoCalibrate(object_points, left_points, right_points, K1, D1, K2, D2,
                                      cv::Size(left.width, left.height), R, T, E, F, cv::CALIB_FIX_INTRINSIC,
                                      cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-10));
  result.T_right_left.linear() = detail::matrix3_from_cv(R);
  result.T_right_left.translation() << T.at<double>(0), T.at<double>(1), T.at<double>(2);
  return result;
}

}  // namespace tiptrack::vision
