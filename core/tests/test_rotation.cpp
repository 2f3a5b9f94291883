#include <gtest/gtest.h>

#include "tiptrack/common/rotation.hpp"

using namespace tiptrack;

TEST(Rotation, RotvecRoundTrip) {
  for (const Vec3& phi : {Vec3(0.3, -0.2, 1.1), Vec3(1e-9, 2e-9, -1e-9), Vec3(0, 0, 3.0)}) {
    const Vec3 back = rotvec_from_quat(quat_from_rotvec(phi));
    EXPECT_LT((back - phi).norm(), 1e-12 * std::max(1.0, phi.norm()));
  }
}

TEST(Rotation, QuatFromRotvecMatchesAngleAxis) {
  const Vec3 phi(0.4, 0.5, -0.6);
  const Quat expected(Eigen::AngleAxisd(phi.norm(), phi.normalized()));
  EXPECT_LT(rotation_angle_between(quat_from_rotvec(phi), expected), 1e-12);
}

TEST(Rotation, SkewIsCrossProduct) {
  const Vec3 a(1, 2, 3), b(-4, 0.5, 2);
  EXPECT_LT((skew(a) * b - a.cross(b)).norm(), 1e-15);
}

TEST(Rotation, EulerRoundTrip) {
  const Vec3 rpy(0.2, -0.4, 2.5);
  EXPECT_LT((euler_from_quat(quat_from_euler(rpy.x(), rpy.y(), rpy.z())) - rpy).norm(), 1e-12);
}
