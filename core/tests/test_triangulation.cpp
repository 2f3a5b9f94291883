// Triangulation: exactness without noise, the covariance against the scatter, the robust consensus against a
// bad camera, and cameras that do not see the point.
#include "tiptrack/vision/thesis_rig.hpp"
#include "tiptrack/vision/triangulation.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace tiptrack {
namespace {

std::vector<PixelObservation> observe(const CameraRig& rig, const Vec3& point, double sigma) {
  std::vector<PixelObservation> obs;
  for (std::size_t i = 0; i < rig.size(); ++i) {
    obs.push_back(PixelObservation{static_cast<int>(i), rig.project(i, point), sigma});
  }
  return obs;
}

TEST(Triangulation, ExactWithoutNoiseForAllThreeMethods) {
  const CameraRig rig = thesis_rig();
  const Vec3 truth = thesis_workspace_centre() + Vec3(0.05, -0.03, 0.02);
  const auto obs = observe(rig, truth, 0.5);
  for (const auto& result : {triangulate_nview(rig, obs), triangulate_robust(rig, obs), triangulate_adjacent_pairs(rig, obs)}) {
    ASSERT_TRUE(result.ok);
    EXPECT_NEAR((result.point_world - truth).norm(), 0.0, 1e-9);
    EXPECT_EQ(result.used, 4);
    for (int c = 0; c < 4; ++c) {
      EXPECT_LT(result.reprojection_px[c], 1e-6);
      EXPECT_LT(result.ray_residual_m[c], 1e-9);
    }
  }
}

// Mahalanobis distance of the N-view error with its own covariance: E[d²] = 3. Over 400 trials the mean of d²
// has standard deviation √(6/400) ≈ 0.12, so [2.6, 3.4] fails only for a covariance wrong by ≳ 12 %.
TEST(Triangulation, CovarianceMatchesTheScatter) {
  const CameraRig rig = thesis_rig();
  const Vec3 centre = thesis_workspace_centre();
  std::mt19937_64 rng(42);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::uniform_real_distribution<double> offset(-0.1, 0.1);
  const double sigma = 0.5;
  double sum_d2 = 0.0;
  const int trials = 400;
  for (int t = 0; t < trials; ++t) {
    const Vec3 truth = centre + Vec3(offset(rng), offset(rng), offset(rng));
    auto obs = observe(rig, truth, sigma);
    for (auto& o : obs) o.pixel += sigma * Vec2(noise(rng), noise(rng));
    const TriangulationResult r = triangulate_nview(rig, obs);
    ASSERT_TRUE(r.ok);
    const Vec3 e = r.point_world - truth;
    sum_d2 += e.dot(r.covariance.inverse() * e);
  }
  EXPECT_GT(sum_d2 / trials, 2.6);
  EXPECT_LT(sum_d2 / trials, 3.4);
}

TEST(Triangulation, RobustRejectsTheBadCameraThePairAverageDoesNot) {
  const CameraRig rig = thesis_rig();
  const Vec3 truth = thesis_workspace_centre();
  auto obs = observe(rig, truth, 0.5);
  obs[1].pixel += Vec2(15.0, 0.0);  // camera 2 wrong by 15 px
  const TriangulationResult robust = triangulate_robust(rig, obs);
  ASSERT_TRUE(robust.ok);
  EXPECT_FALSE(robust.inlier[1]);
  EXPECT_EQ(robust.used, 3);
  EXPECT_LT((robust.point_world - truth).norm(), 1e-9);
  EXPECT_GT(robust.reprojection_px[1], 10.0);
  const TriangulationResult pairs = triangulate_adjacent_pairs(rig, obs);
  const TriangulationResult plain = triangulate_nview(rig, obs);
  EXPECT_GT((pairs.point_world - truth).norm(), 1e-3);  // millimetres off
  EXPECT_GT((plain.point_world - truth).norm(), 1e-3);
}

TEST(Triangulation, HandlesCamerasThatDoNotSeeThePoint) {
  const CameraRig rig = thesis_rig();
  const Vec3 truth = thesis_workspace_centre();
  auto obs = observe(rig, truth, 0.5);
  obs[2].pixel = Vec2::Constant(std::nan(""));  // camera 3: not seen
  const TriangulationResult robust = triangulate_robust(rig, obs);
  ASSERT_TRUE(robust.ok);
  EXPECT_EQ(robust.observed, 3);
  EXPECT_FALSE(robust.observed_by[2]);
  EXPECT_TRUE(std::isnan(robust.reprojection_px[2]));
  EXPECT_NEAR((robust.point_world - truth).norm(), 0.0, 1e-9);
  // The thesis average is left with the one pair 1&2 (2&3 and 3&4 lack camera 3).
  const TriangulationResult pairs = triangulate_adjacent_pairs(rig, obs);
  ASSERT_TRUE(pairs.ok);
  EXPECT_EQ(pairs.iterations, 1);
  EXPECT_FALSE(pairs.inlier[3]);
  // Only one camera: nothing to triangulate, an honest failure.
  const std::vector<PixelObservation> single{obs[0]};
  EXPECT_FALSE(triangulate_robust(rig, single).ok);
  EXPECT_FALSE(triangulate_adjacent_pairs(rig, single).ok);
  // Two cameras: no vote possible, the N-view solution.
  const std::vector<PixelObservation> two{obs[0], obs[3]};
  const TriangulationResult r2 = triangulate_robust(rig, two);
  ASSERT_TRUE(r2.ok);
  EXPECT_EQ(r2.used, 2);
}

}  // namespace
}  // namespace tiptrack
