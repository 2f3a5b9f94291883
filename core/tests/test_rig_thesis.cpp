// The thesis preset: Table 4 poses against Table 5's pairwise extrinsics, and the geometry of the rig.
#include "tiptrack/common/rotation.hpp"
#include "tiptrack/vision/coverage.hpp"
#include "tiptrack/vision/thesis_rig.hpp"

#include <gtest/gtest.h>

namespace tiptrack {
namespace {

TEST(ThesisRig, AdjacentRotationsFromTable4AgreeWithTable5ButTranslationsDoNot) {
  const CameraRig rig = thesis_rig();
  for (const ThesisStereoPair& pair : thesis_table5()) {
    const Eigen::Isometry3d t = T_right_left(rig.camera(pair.left), rig.camera(pair.right));
    const Quat from_table4(t.linear());
    const Quat from_table5 = quat_from_rotvec(pair.rotation_vector);
    // Measured 0.0053–0.0061 rad: the two tables are the same calibration to about 0.01 rad.
    EXPECT_LT(rotation_angle_between(from_table4, from_table5), 0.01) << pair.left;
    const double table4_baseline = t.translation().norm();   // = distance of the camera centres
    const double table5_baseline = pair.translation.norm();
    EXPECT_GT(table4_baseline, 0.39);
    EXPECT_LT(table4_baseline, 0.41);
    EXPECT_GT(table5_baseline, 0.445);
    EXPECT_LT(table5_baseline, 0.48);
    EXPECT_GT(table5_baseline - table4_baseline, 0.04);  // 43–84 mm apart: not the same translation
    EXPECT_GT((t.translation() - pair.translation).norm(), 0.1);
  }
}

TEST(ThesisRig, CamerasSitAboveTheBoardAndLookAtTheWorkspace) {
  const CameraRig rig = thesis_rig();
  ASSERT_EQ(rig.size(), 4u);
  const Vec3 centre = thesis_workspace_centre();
  EXPECT_NEAR(centre.x(), 0.136, 2e-3);
  EXPECT_NEAR(centre.y(), -0.600, 2e-3);
  EXPECT_NEAR(centre.z(), 0.239, 2e-3);
  for (std::size_t i = 0; i < rig.size(); ++i) {
    EXPECT_GT(rig.camera(i).centre().z(), 0.8);
    EXPECT_LT(rig.camera(i).optical_axis().z(), -0.8);  // looking down at the board
    EXPECT_TRUE(rig.sees(i, centre, VisibilityOptions{}));
  }
  // NED: the board's up (+z world) is −z in the navigation frame.
  EXPECT_TRUE((rig.T_nav_world().linear() * Vec3::UnitZ()).isApprox(-Vec3::UnitZ()));
  EXPECT_NEAR(thesis_mean_baseline(), 0.398, 0.003);
}

TEST(ThesisRig, IntrinsicsFollowTable3UnderTheDocumentedPixelPitch) {
  const CameraIntrinsics c = thesis_intrinsics(0);
  EXPECT_NEAR(c.fx, 3.865e-3 * 0.7776 / 15e-6, 1e-9);
  EXPECT_NEAR(c.fy, 3.865e-3 / 15e-6, 1e-9);
  EXPECT_EQ(c.width, 320);
  EXPECT_EQ(c.height, 240);
  EXPECT_EQ(c.k1, -0.3494);
  EXPECT_EQ(c.p2, -0.0030);
}

}  // namespace
}  // namespace tiptrack
