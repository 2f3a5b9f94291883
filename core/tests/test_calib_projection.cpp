// The Ceres-templated projection (calib_projection.hpp) is OpenCV's: compare with cv::projectPoints.
#include "tiptrack/vision/calib_projection.hpp"

#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>

#include <random>

namespace tv = tiptrack::vision;

TEST(CalibProjection, MatchesCvProjectPoints) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  double worst = 0.0;
  for (int trial = 0; trial < 200; ++trial) {
    const double intrinsics[9] = {400 + 300 * (unit(rng) + 1), 400 + 300 * (unit(rng) + 1), 320 + 20 * unit(rng),
                                  240 + 20 * unit(rng),        0.3 * unit(rng),              0.1 * unit(rng),
                                  0.005 * unit(rng),           0.005 * unit(rng),            0.02 * unit(rng)};
    const double point[3] = {0.4 * unit(rng), 0.3 * unit(rng), 1.0 + 0.5 * (unit(rng) + 1)};
    double pixel[2];
    tv::project_opencv(intrinsics, point, pixel);
    const cv::Mat K = (cv::Mat_<double>(3, 3) << intrinsics[0], 0, intrinsics[2], 0, intrinsics[1], intrinsics[3], 0, 0, 1);
    const cv::Mat D = (cv::Mat_<double>(1, 5) << intrinsics[4], intrinsics[5], intrinsics[6], intrinsics[7], intrinsics[8]);
    std::vector<cv::Point3d> object{{point[0], point[1], point[2]}};
    std::vector<cv::Point2d> image;
    cv::projectPoints(object, cv::Mat::zeros(3, 1, CV_64F), cv::Mat::zeros(3, 1, CV_64F), K, D, image);
    worst = std::max({worst, std::abs(image[0].x - pixel[0]), std::abs(image[0].y - pixel[1])});
  }
  EXPECT_LT(worst, 1e-9);
}
