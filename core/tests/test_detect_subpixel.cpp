// Sub-pixel detector (detect_subpixel.hpp): accuracy and covariance against the scatter on rendered blobs,
// honest failures (nothing there, truncated at the border, a neighbour's light, asymmetry), the nearest-peak
// choice, and the full-frame blob search.
#include "render_detect_fixtures.hpp"
#include "tiptrack/vision/detect_subpixel.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace tiptrack::vision {
namespace {

using testing::small_intrinsics;
using testing::tip_scene;
using testing::translation;

cv::Rect window_at(const Vec2& p, const cv::Mat& image) { return centred_window(p, cv::Size(21, 21), image.size()); }

// 300 static tips at random sub-pixel positions with the default noise (g = 50 e⁻/DN, 1 DN read noise). With its
// own covariance the error's squared Mahalanobis distance has mean 2 (χ², 2 dof); over 300 draws the sample
// mean has σ = √(4/300) ≈ 0.12, so [1.6, 2.6] fails only for a covariance off by ≳ 20 %. The measured 2.2 is
// above 2 because the covariance leaves out the renderer's own error (≤ 0.015 px noiseless: 8-bit rounding and
// the 6×6-sample coverage) and the background estimate's error.
TEST(SubpixelDetector, ErrorMatchesItsCovarianceOnRenderedTips) {
  const CameraModel camera(small_intrinsics(false));
  FrameRenderer renderer;
  SubpixelDetectorOptions options;
  options.electrons_per_dn = 50.0;
  SubpixelDetector detector(options);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> offset(-0.03, 0.03);
  cv::Mat image;
  double sum_d2 = 0, sum_e2 = 0;
  const int trials = 300;
  for (int k = 0; k < trials; ++k) {
    const RenderTruth& truth = renderer.render(camera, Eigen::Isometry3d::Identity(),
                                               tip_scene(translation(offset(rng), offset(rng), 0.8)), 0.0, k, 0, image);
    const Vec2 p = truth.markers[0].pixel;
    const MarkerDetection d = detector.detect(image, window_at(p + Vec2(0.7, -0.4), image));
    ASSERT_TRUE(d.found()) << to_string(d.status);
    const Vec2 e = d.pixel - p;
    sum_e2 += e.squaredNorm();
    sum_d2 += e.dot(d.covariance.inverse() * e);
    EXPECT_GT(d.snr, 50.0);
    EXPECT_NEAR(d.background_dn, 20.0, 0.5);
  }
  EXPECT_LT(std::sqrt(sum_e2 / trials), 0.06);  // measured ≈ 0.035 px
  EXPECT_GT(sum_d2 / trials, 1.6);
  EXPECT_LT(sum_d2 / trials, 2.6);
}

TEST(SubpixelDetector, ReportsNothingThereHonestly) {
  const CameraModel camera(small_intrinsics(false));
  FrameRenderer renderer;
  cv::Mat image;
  renderer.render(camera, Eigen::Isometry3d::Identity(), tip_scene(translation(0.5, 0.0, 0.8)), 0.0, 0, 0, image);  // out of view
  SubpixelDetector detector;
  const MarkerDetection d = detector.detect(image, window_at(Vec2(64, 48), image));
  EXPECT_EQ(d.status, DetectionStatus::kLowContrast);
  EXPECT_FALSE(d.found());
  EXPECT_TRUE(std::isnan(d.pixel.x()));
  EXPECT_TRUE(detector.find_blobs(image).empty());
}

TEST(SubpixelDetector, TruncatedAtTheImageBorder) {
  const CameraModel camera(small_intrinsics(false));
  FrameRenderer renderer;
  cv::Mat image;
  // Centre 1.5 px inside the left border.
  const double x = (1.5 - 63.5) / 220.0 * 0.8;
  const RenderTruth& t = renderer.render(camera, Eigen::Isometry3d::Identity(), tip_scene(translation(x, 0.0, 0.8)), 0.0, 0, 0, image);
  ASSERT_TRUE(t.markers[0].in_image);
  const MarkerDetection d = SubpixelDetector().detect(image, window_at(t.markers[0].pixel, image));
  EXPECT_EQ(d.status, DetectionStatus::kTruncated);
}

RenderScene two_tips(const Vec3& a, const Vec3& b, double radiance_b) {
  RenderScene scene;
  scene.tool.markers = {SphereMarker{"a", Vec3::Zero(), 0.004, 220.0}, SphereMarker{"b", b - a, 0.004, radiance_b}};
  scene.T_world_tool = constant_twist_motion(translation(a.x(), a.y(), a.z()), 0.0, Vec3::Zero(), Vec3::Zero());
  return scene;
}

TEST(SubpixelDetector, TakesThePeakNearestTheWindowCentreAndFlagsANeighboursLight) {
  const CameraModel camera(small_intrinsics(false));
  FrameRenderer renderer;
  cv::Mat image;
  SubpixelDetector detector;
  // Two blobs 11 px apart, the dimmer one on the right: a window centred near it keeps it.
  const double px = 0.8 / 220.0;
  const RenderTruth far = renderer.render(camera, Eigen::Isometry3d::Identity(),
                                          two_tips(Vec3(-5.5 * px, 0, 0.8), Vec3(5.5 * px, 0, 0.8), 90.0), 0.0, 0, 0, image);
  // Within 4σ of their own covariance (the dim one has σ ≈ 0.07 px per axis).
  auto within = [](const MarkerDetection& d, const Vec2& truth) {
    const Vec2 e = d.pixel - truth;
    return std::sqrt(e.dot(d.covariance.inverse() * e));
  };
  const MarkerDetection right = detector.detect(image, window_at(far.markers[1].pixel + Vec2(1.0, 0.5), image));
  ASSERT_TRUE(right.found()) << to_string(right.status);
  EXPECT_LT(within(right, far.markers[1].pixel), 4.0);
  const MarkerDetection left = detector.detect(image, window_at(far.markers[0].pixel, image));
  ASSERT_TRUE(left.found()) << to_string(left.status);
  EXPECT_LT(within(left, far.markers[0].pixel), 4.0);
  // 5 px apart: each one's aperture holds light of the other.
  const RenderTruth near = renderer.render(camera, Eigen::Isometry3d::Identity(),
                                           two_tips(Vec3(-2.5 * px, 0, 0.8), Vec3(2.5 * px, 0, 0.8), 90.0), 0.0, 1, 0, image);
  const MarkerDetection blended = detector.detect(image, window_at(near.markers[0].pixel, image));
  EXPECT_TRUE(blended.status == DetectionStatus::kBlended || blended.status == DetectionStatus::kAsymmetric)
      << to_string(blended.status);
  EXPECT_FALSE(blended.found());
}

TEST(SubpixelDetector, FindBlobsRanksByFlux) {
  const CameraModel camera(small_intrinsics(false));
  FrameRenderer renderer;
  cv::Mat image;
  const double px = 0.8 / 220.0;
  const RenderTruth& t = renderer.render(camera, Eigen::Isometry3d::Identity(),
                                         two_tips(Vec3(-20 * px, 5 * px, 0.8), Vec3(25 * px, -10 * px, 0.8), 80.0), 0.0, 0, 0, image);
  SubpixelDetector detector;
  const std::vector<BlobCandidate>& blobs = detector.find_blobs(image);
  ASSERT_EQ(blobs.size(), 2u);
  EXPECT_GT(blobs[0].flux_dn, blobs[1].flux_dn);
  EXPECT_LT((blobs[0].centroid - t.markers[0].pixel).norm(), 0.5);
  EXPECT_LT((blobs[1].centroid - t.markers[1].pixel).norm(), 0.5);
}

TEST(SubpixelDetector, OptionsAndImageTypeAreValidated) {
  SubpixelDetectorOptions o;
  o.min_snr = 0;
  EXPECT_THROW(SubpixelDetector{o}, std::invalid_argument);
  SubpixelDetector detector;
  const cv::Mat wrong(32, 32, CV_32F, cv::Scalar(0));
  EXPECT_THROW(detector.detect(wrong, cv::Rect(0, 0, 21, 21)), std::invalid_argument);
}

}  // namespace
}  // namespace tiptrack::vision
