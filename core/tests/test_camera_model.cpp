// CameraModel: analytic Jacobians against central finite differences, and unprojection inverting projection.
#include "tiptrack/vision/camera_model.hpp"

#include <gtest/gtest.h>

#include <random>

namespace tiptrack {
namespace {

CameraIntrinsics strong_lens() {
  CameraIntrinsics c;
  c.fx = 420.0;
  c.fy = 410.0;
  c.skew = 1.5;
  c.cx = 318.0;
  c.cy = 244.0;
  c.k1 = -0.30;
  c.k2 = 0.12;
  c.k3 = -0.01;
  c.p1 = 0.002;
  c.p2 = -0.003;
  return c;
}

Eigen::Isometry3d pose(const Vec3& rotation_vector, const Vec3& translation) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = Eigen::AngleAxisd(rotation_vector.norm(), rotation_vector.normalized()).toRotationMatrix();
  t.translation() = translation;
  return t;
}

// Central differences with step h have truncation error O(h²·f''') ≈ 1e-10 relative here and rounding
// O(ε·f/h) ≈ 1e-16·500/1e-6 ≈ 5e-8 px; 1e-6 relative to the Jacobian's scale bounds both.
constexpr double kStep = 1e-6;

TEST(CameraModel, PointAndIntrinsicJacobiansMatchFiniteDifferences) {
  const CameraModel model(strong_lens());
  const Vec3 p(0.12, -0.08, 0.9);
  Mat23 d_point;
  Mat2Intrinsics d_intr;
  model.project(p, &d_point, &d_intr);
  for (int k = 0; k < 3; ++k) {
    Vec3 dp = Vec3::Zero();
    dp[k] = kStep;
    const Vec2 numeric = (model.project(p + dp) - model.project(p - dp)) / (2 * kStep);
    EXPECT_NEAR((numeric - d_point.col(k)).norm(), 0.0, 1e-6 * d_point.norm()) << "point axis " << k;
  }
  const IntrinsicVector base = strong_lens().as_vector();
  for (int k = 0; k < kIntrinsicCount; ++k) {
    IntrinsicVector plus = base, minus = base;
    plus[k] += kStep;
    minus[k] -= kStep;
    const Vec2 numeric = (CameraModel(CameraIntrinsics::from_vector(plus, 640, 480)).project(p) -
                          CameraModel(CameraIntrinsics::from_vector(minus, 640, 480)).project(p)) /
                         (2 * kStep);
    EXPECT_NEAR((numeric - d_intr.col(k)).norm(), 0.0, 1e-6 * (1.0 + d_intr.col(k).norm())) << "intrinsic " << k;
  }
}

TEST(CameraModel, PoseAndWorldPointJacobiansMatchFiniteDifferences) {
  const CameraModel model(strong_lens());
  const Eigen::Isometry3d T_world_cam = pose(Vec3(0.3, -2.0, 0.4), Vec3(0.5, -0.2, 1.1));
  const Vec3 point_cam(-0.1, 0.15, 0.8);
  const Vec3 point_world = T_world_cam * point_cam;
  Mat23 d_world;
  Mat26 d_pose;
  model.project(point_world, T_world_cam, &d_world, &d_pose);
  for (int k = 0; k < 3; ++k) {
    Vec3 dp = Vec3::Zero();
    dp[k] = kStep;
    const Vec2 numeric =
        (model.project(point_world + dp, T_world_cam) - model.project(point_world - dp, T_world_cam)) / (2 * kStep);
    EXPECT_NEAR((numeric - d_world.col(k)).norm(), 0.0, 1e-6 * d_world.norm());
  }
  for (int k = 0; k < 6; ++k) {
    Vec3 phi = Vec3::Zero(), rho = Vec3::Zero();
    (k < 3 ? phi[k] : rho[k - 3]) = kStep;
    const auto perturbed = [&](double sign) {
      Eigen::Isometry3d delta = Eigen::Isometry3d::Identity();
      if (phi.norm() > 0) delta.linear() = Eigen::AngleAxisd(sign * kStep, phi.normalized()).toRotationMatrix();
      delta.translation() = sign * rho;
      return model.project(point_world, T_world_cam * delta);
    };
    const Vec2 numeric = (perturbed(1.0) - perturbed(-1.0)) / (2 * kStep);
    EXPECT_NEAR((numeric - d_pose.col(k)).norm(), 0.0, 1e-6 * d_pose.norm()) << "pose " << k;
  }
}

TEST(CameraModel, UnprojectInvertsProjectOverTheImage) {
  const CameraModel model(strong_lens());
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0.0, 639.0), v(0.0, 479.0);
  for (int i = 0; i < 2000; ++i) {
    const Vec2 pixel(u(rng), v(rng));
    const Vec3 ray = model.unproject(pixel);
    ASSERT_TRUE(ray.allFinite());
    EXPECT_NEAR((model.project(ray) - pixel).norm(), 0.0, 1e-9);
  }
}

TEST(CameraModel, UndistortIsNaNBeyondTheFold) {
  CameraIntrinsics c = strong_lens();
  c.k1 = -0.5;
  c.k2 = 0.0;
  c.k3 = 0.0;
  c.p1 = c.p2 = 0.0;
  const CameraModel model(c);
  // r(1 − 0.5 r²) peaks at r² = 2/3 with value 0.544: distorted radii beyond it have no preimage.
  EXPECT_NEAR(model.monotonic_radius_sq(), 2.0 / 3.0, 1e-9);
  const Vec2 beyond(c.cx + c.fx * 0.6, c.cy);
  EXPECT_FALSE(model.undistort(beyond).allFinite());
  EXPECT_TRUE(model.undistort(Vec2(c.cx + c.fx * 0.5, c.cy)).allFinite());
}

TEST(CameraModel, OpenCvConstructorReadsKAndD) {
  Mat3 k;
  k << 500, 0, 320, 0, 505, 240, 0, 0, 1;
  const double d[5] = {-0.1, 0.02, 0.001, -0.002, 0.003};
  const CameraIntrinsics c = CameraIntrinsics::from_opencv(k, d, 5, 640, 480);
  EXPECT_EQ(c.k1, -0.1);
  EXPECT_EQ(c.k2, 0.02);
  EXPECT_EQ(c.p1, 0.001);
  EXPECT_EQ(c.p2, -0.002);
  EXPECT_EQ(c.k3, 0.003);
  EXPECT_TRUE(c.camera_matrix().isApprox(k));
  const double rational[8] = {0, 0, 0, 0, 0, 0.1, 0, 0};
  EXPECT_THROW(CameraIntrinsics::from_opencv(k, rational, 8, 640, 480), std::invalid_argument);
}

}  // namespace
}  // namespace tiptrack
