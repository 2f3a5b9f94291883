// Layout generator (thesis eq. 3.1) and coverage analysis.
#include "tiptrack/vision/coverage.hpp"
#include "tiptrack/vision/rig_layout.hpp"
#include "tiptrack/vision/thesis_rig.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace tiptrack {
namespace {

TEST(RigLayout, SemicircleOfFourHasTheBaselineOfEquation31) {
  ArcLayoutOptions o;
  o.radius = 0.8;
  o.height = 0.5;
  o.intrinsics = intrinsics_from_fov(60.0 * M_PI / 180.0, 640, 480);
  const CameraRig rig = make_arc_rig(o);
  ASSERT_EQ(rig.size(), 4u);
  const double inradius = o.radius * std::cos(M_PI / 8.0);
  for (std::size_t i = 0; i + 1 < rig.size(); ++i) {
    EXPECT_NEAR((rig.camera(i + 1).centre() - rig.camera(i).centre()).norm(), 2 * inradius * std::tan(M_PI / 8.0),
                1e-12);
  }
  // Aimed at the centre: the centre projects to the principal point of every camera.
  for (std::size_t i = 0; i < rig.size(); ++i) {
    const Vec2 pixel = rig.project(i, o.centre);
    EXPECT_NEAR(pixel.x(), o.intrinsics.cx, 1e-9);
    EXPECT_NEAR(pixel.y(), o.intrinsics.cy, 1e-9);
    EXPECT_NEAR(rig.camera(i).centre().z(), o.height, 1e-12);
  }
}

TEST(RigLayout, FullCirclesOfEightAndTwelveCloseTheRing) {
  for (const int n : {8, 12}) {
    ArcLayoutOptions o;
    o.count = n;
    o.spacing = 2 * M_PI / n;
    const CameraRig rig = make_arc_rig(o);
    const double closing = (rig.camera(0).centre() - rig.camera(n - 1).centre()).norm();
    EXPECT_NEAR(closing, arc_baseline(o.radius, o.spacing), 1e-12) << n;
  }
}

TEST(RigLayout, RadiusForWorkspaceSpansTheWidthAtTheCentre) {
  const double fov = 50.0 * M_PI / 180.0, width = 0.5;
  const double radius = radius_for_workspace(width, fov, 0.3);
  EXPECT_NEAR(std::hypot(radius, 0.3) * std::tan(fov / 2) * 2, width, 1e-12);
  EXPECT_THROW(radius_for_workspace(0.1, fov, 0.3), std::invalid_argument);
}

TEST(Coverage, CountsAPointSeenByAllAndNone) {
  ArcLayoutOptions o;
  o.intrinsics = intrinsics_from_fov(60.0 * M_PI / 180.0, 640, 480);
  const CameraRig rig = make_arc_rig(o);
  WorkspaceGrid grid;
  grid.minimum = grid.maximum = Vec3::Zero();
  grid.nx = grid.ny = grid.nz = 1;
  const CoverageResult at_centre = compute_coverage(rig, grid, VisibilityOptions{});
  EXPECT_EQ(at_centre.counts[0], 4);
  EXPECT_EQ(at_centre.fraction_at_least_3, 1.0);
  grid.minimum = grid.maximum = Vec3(0, 0, 5.0);  // above every camera: behind all of them
  EXPECT_EQ(compute_coverage(rig, grid, VisibilityOptions{}).counts[0], 0);
}

// Semicircle versus straight-line coverage (C++ side). (A) The thesis geometry itself (cameras ≈ 0.84 m from the
// centre, 77°×50° field): a 0.5 m cube is seen by ≥ 2 cameras everywhere for both the arc and a straight line of
// four at the same distance, baseline and height; the arc is ahead at ≥ 3 cameras. (B) A semicircle sized by the
// generator for the 0.5 m workspace (slant range where the 50° vertical field spans 0.5 m, thesis tilt and
// intrinsics) against the line at the same distance: the arc covers more with ≥ 2 (measured 0.987 vs 0.943 on 21³).
TEST(Coverage, ThesisSemicircleBeatsAStraightLineOnAHalfMetreCube) {
  ArcLayoutOptions o = thesis_layout_options();
  WorkspaceGrid grid;
  grid.minimum = o.centre - Vec3::Constant(0.25);
  grid.maximum = o.centre + Vec3::Constant(0.25);
  grid.nx = grid.ny = grid.nz = 21;
  const VisibilityOptions visibility;
  const CoverageResult preset = compute_coverage(thesis_rig(), grid, visibility);
  const CoverageResult line = compute_coverage(make_line_rig(o, thesis_mean_baseline()), grid, visibility);
  EXPECT_GE(preset.fraction_at_least_2, line.fraction_at_least_2);
  EXPECT_GT(preset.fraction_at_least_3, line.fraction_at_least_3);

  const double vertical_half_fov = std::atan(0.5 * o.intrinsics.height / o.intrinsics.fy);
  const double slant = 0.25 / std::tan(vertical_half_fov);
  o.radius = slant * std::cos(o.tilt);
  o.height = slant * std::sin(o.tilt);
  const double arc2 = compute_coverage(make_arc_rig(o), grid, visibility).fraction_at_least_2;
  const double line2 =
      compute_coverage(make_line_rig(o, arc_baseline(o.radius, o.spacing)), grid, visibility).fraction_at_least_2;
  EXPECT_GT(arc2, line2 + 0.02);
  std::printf("(A) preset >=2 %.3f >=3 %.3f | line >=2 %.3f >=3 %.3f\n(B) arc >=2 %.3f | line >=2 %.3f\n",
              preset.fraction_at_least_2, preset.fraction_at_least_3, line.fraction_at_least_2,
              line.fraction_at_least_3, arc2, line2);
}

}  // namespace
}  // namespace tiptrack
