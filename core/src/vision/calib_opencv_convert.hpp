#pragma once
// Private helpers (src only): conversions between Eigen calibration types and OpenCV containers.
#include "tiptrack/vision/calib_single.hpp"

#include <opencv2/core.hpp>
#include <opencv2/calib3d.hpp>

#include <vector>

namespace tiptrack::vision::detail {

inline std::vector<cv::Point2f> to_cv_points(const ImagePoints& points) {
  std::vector<cv::Point2f> out(static_cast<std::size_t>(points.rows()));
  for (Eigen::Index k = 0; k < points.rows(); ++k)
    out[static_cast<std::size_t>(k)] = cv::Point2f(static_cast<float>(points(k, 0)), static_cast<float>(points(k, 1)));
  return out;
}

inline std::vector<cv::Point3f> to_cv_points(const ObjectPoints& points) {
  std::vector<cv::Point3f> out(static_cast<std::size_t>(points.rows()));
  for (Eigen::Index k = 0; k < points.rows(); ++k)
    out[static_cast<std::size_t>(k)] = cv::Point3f(static_cast<float>(points(k, 0)), static_cast<float>(points(k, 1)),
                                                   static_cast<float>(points(k, 2)));
  return out;
}

inline cv::Mat to_cv(const Eigen::Matrix3d& m) {
  cv::Mat out(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out.at<double>(r, c) = m(r, c);
  return out;
}

inline cv::Mat to_cv(const Distortion5& d) {
  cv::Mat out(1, 5, CV_64F);
  for (int k = 0; k < 5; ++k) out.at<double>(0, k) = d(k);
  return out;
}

inline Eigen::Matrix3d matrix3_from_cv(const cv::Mat& m) {
  Eigen::Matrix3d out;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out(r, c) = m.at<double>(r, c);
  return out;
}

inline Eigen::Isometry3d pose_from_rvec_tvec(const cv::Mat& rvec, const cv::Mat& tvec) {
  cv::Mat rotation;
  cv::Rodrigues(rvec, rotation);
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() = matrix3_from_cv(rotation);
  pose.translation() << tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2);
  return pose;
}

}  // namespace tiptrack::vision::detail
