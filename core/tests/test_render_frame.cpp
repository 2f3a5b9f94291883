// Synthetic renderer (render_frame.hpp): determinism, truth = CameraModel projection, lens distortion, motion
// blur, interlaced fields, occlusion, out-of-view markers and the noise model. Noiseless renders still round
// to 8 bits; the rounding moves a blob's centroid by ≲ 0.005 px (≈ 0.29 DN·√Σd² / flux), hence the 0.02–0.03 px
// tolerances below.
#include "render_detect_fixtures.hpp"
#include "tiptrack/vision/detect_subpixel.hpp"
#include "tiptrack/vision/thesis_rig.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace tiptrack::vision {
namespace {

using testing::intensity_centroid;
using testing::small_intrinsics;
using testing::tip_scene;
using testing::translation;

RenderOptions noiseless() {
  RenderOptions o;
  o.sensor.noise = false;
  return o;
}

RenderScene thesis_pen_scene() {
  RenderScene scene;
  scene.tool = ToolModel::ir_pen();
  scene.T_world_tool = constant_twist_motion(translation(0.136, -0.600, 0.239) * Eigen::Isometry3d(Eigen::AngleAxisd(0.3, Vec3::UnitX())),
                                             0.0, Vec3(0.2, -0.1, 0.05), Vec3(0.0, 0.5, 0.2));
  return scene;
}

TEST(RenderFrame, SameSeedFrameAndCameraGiveTheSameImageWhateverTheOrder) {
  const CameraRig rig = thesis_rig();
  const RenderScene scene = thesis_pen_scene();
  FrameRenderer a, b;
  cv::Mat a0, a1, b0, b1, other_frame, other_seed;
  a.render(rig.camera(0).model, rig.camera(0).T_world_cam, scene, 0.1, 7, 0, a0);
  a.render(rig.camera(1).model, rig.camera(1).T_world_cam, scene, 0.1, 7, 1, a1);
  b.render(rig.camera(1).model, rig.camera(1).T_world_cam, scene, 0.1, 7, 1, b1);
  b.render(rig.camera(0).model, rig.camera(0).T_world_cam, scene, 0.1, 7, 0, b0);
  EXPECT_EQ(cv::norm(a0, b0, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(a1, b1, cv::NORM_INF), 0.0);
  // Same scene and time, another frame index or camera index: other noise.
  a.render(rig.camera(0).model, rig.camera(0).T_world_cam, scene, 0.1, 8, 0, other_frame);
  EXPECT_GT(cv::norm(a0, other_frame, cv::NORM_L1), 0.0);
  cv::Mat other_camera;
  a.render(rig.camera(0).model, rig.camera(0).T_world_cam, scene, 0.1, 7, 1, other_camera);
  EXPECT_GT(cv::norm(a0, other_camera, cv::NORM_L1), 0.0);
  RenderOptions seeded;
  seeded.seed = 2;
  FrameRenderer(seeded).render(rig.camera(0).model, rig.camera(0).T_world_cam, scene, 0.1, 7, 0, other_seed);
  EXPECT_GT(cv::norm(a0, other_seed, cv::NORM_L1), 0.0);
}

TEST(RenderFrame, TruthIsTheCameraModelProjectionOfTheMarkerCentres) {
  const CameraRig rig = thesis_rig();
  const RenderScene scene = thesis_pen_scene();
  FrameRenderer renderer;
  cv::Mat image;
  for (std::size_t c = 0; c < rig.size(); ++c) {
    const RenderTruth& truth = renderer.render(rig.camera(c).model, rig.camera(c).T_world_cam, scene, 0.25, 3,
                                               static_cast<int>(c), image);
    ASSERT_EQ(truth.markers.size(), 2u);
    for (std::size_t m = 0; m < 2; ++m) {
      const Vec3 world = scene.T_world_tool(0.25) * scene.tool.markers[m].centre_tool;
      const Vec2 expected = rig.camera(c).model.project(world, rig.camera(c).T_world_cam);
      EXPECT_LT((truth.markers[m].pixel - expected).norm(), 1e-9) << "camera " << c << " marker " << m;
      EXPECT_TRUE(truth.markers[m].in_image);
      EXPECT_NEAR(truth.markers[m].visible_fraction, 1.0, 1e-12);
      EXPECT_TRUE(truth.markers[m].roi.contains(cv::Point(static_cast<int>(expected.x()), static_cast<int>(expected.y()))));
    }
  }
}

TEST(RenderFrame, LensDistortionPutsAnOffCentreSphereWhereTheModelSays) {
  const CameraModel distorted(small_intrinsics(true));
  const CameraModel pinhole(small_intrinsics(false));
  const Vec3 centre(0.26 * 0.8, -0.19 * 0.8, 0.8);  // near the top-right corner
  FrameRenderer renderer(noiseless());
  cv::Mat image;
  const RenderTruth& truth = renderer.render(distorted, Eigen::Isometry3d::Identity(), tip_scene(translation(centre.x(), centre.y(), centre.z())), 0.0, 0, 0, image);
  const Vec2 model = distorted.project(centre);
  ASSERT_LT((truth.markers[0].pixel - model).norm(), 1e-9);
  const Vec2 measured = intensity_centroid(image, model, 5.0, 20.0);
  EXPECT_LT((measured - model).norm(), 0.03);
  // The distortion is large here: the pinhole image is more than 2 px away.
  EXPECT_GT((pinhole.project(centre) - model).norm(), 2.0);
}

TEST(RenderFrame, MotionBlurredBlobCentroidIsTheMidExposureImage) {
  // Constant image velocity: no distortion, motion parallel to the image plane at constant depth.
  const CameraModel camera(small_intrinsics(false));
  const Vec3 velocity(0.6, -0.3, 0.0);  // 165, −82.5 px/s: a 3.1 px streak over 1/60 s
  RenderOptions options = noiseless();
  FrameRenderer renderer(options);
  cv::Mat moving, still;
  const RenderTruth truth = renderer.render(camera, Eigen::Isometry3d::Identity(), tip_scene(translation(0.01, 0.005, 0.8), velocity), 0.0, 0, 0, moving);
  renderer.render(camera, Eigen::Isometry3d::Identity(), tip_scene(translation(0.01, 0.005, 0.8)), 0.0, 0, 0, still);
  const Vec2 image_velocity = 220.0 / 0.8 * velocity.head<2>();
  const double exposure = options.exposure.exposure_s;
  const Vec2 start = truth.markers[0].pixel - 0.5 * exposure * image_velocity;
  ASSERT_GT((truth.markers[0].pixel - start).norm(), 1.5);  // the test can tell mid-exposure from the start

  SubpixelDetector detector;
  const MarkerDetection d = detector.detect(moving, centred_window(truth.markers[0].pixel, cv::Size(21, 21), moving.size()));
  ASSERT_TRUE(d.found()) << to_string(d.status);
  EXPECT_LT((d.pixel - truth.markers[0].pixel).norm(), 0.02);
  // The streak adds L²/12 (L = |v|·E, 16 stratified sub-frames: × (1 − 1/16²)) to the second moment along it.
  const MarkerDetection s = detector.detect(still, centred_window(truth.markers[0].pixel, cv::Size(21, 21), still.size()));
  ASSERT_TRUE(s.found());
  const Vec2 along = image_velocity.normalized();
  const double length = image_velocity.norm() * exposure;
  const double added = along.dot(d.second_moments * along) - along.dot(s.second_moments * along);
  EXPECT_NEAR(added, length * length / 12.0 * (1.0 - 1.0 / 256.0), 0.1 * length * length / 12.0);
}

TEST(RenderFrame, InterlacedFieldsAreExposedHalfAFieldPeriodEitherSideOfTheFrameTime) {
  const CameraModel camera(small_intrinsics(false));
  const Vec3 velocity(0.3, 0.6, 0.0);  // 82.5, 165 px/s: the fields are (1.4, 2.8) px apart
  RenderOptions options = noiseless();
  options.exposure.interlaced = true;
  FrameRenderer renderer(options);
  cv::Mat image;
  const RenderScene scene = tip_scene(translation(0.0, -0.01, 0.8), velocity);
  const RenderTruth truth = renderer.render(camera, Eigen::Isometry3d::Identity(), scene, 0.0, 0, 0, image);
  const double half = 0.5 * options.exposure.field_period_s;
  const MarkerTruth& m = truth.markers[0];
  EXPECT_LT((m.field_pixel[0] - camera.project(scene.T_world_tool(-half).translation())).norm(), 1e-9);
  EXPECT_LT((m.field_pixel[1] - camera.project(scene.T_world_tool(half).translation())).norm(), 1e-9);
  // Each field's rows show the blob at that field's time (every other row: sampling bias ≲ 0.03 px).
  for (int field = 0; field < 2; ++field) {
    const Vec2 c = intensity_centroid(image, m.field_pixel[field], 5.0, 20.0, field);
    EXPECT_LT((c - m.field_pixel[field]).norm(), 0.06) << "field " << field;
  }
  ASSERT_GT((m.field_pixel[1] - m.field_pixel[0]).norm(), 3.0);
  // The sub-pixel detector's field-averaged centroid gives the frame-time truth.
  SubpixelDetectorOptions o;
  o.interlaced_fields = true;
  const MarkerDetection d = SubpixelDetector(o).detect(image, centred_window(m.pixel, cv::Size(21, 21), image.size()));
  ASSERT_TRUE(d.found()) << to_string(d.status);
  EXPECT_LT((d.pixel - m.pixel).norm(), 0.05);
}

TEST(RenderFrame, OccludersAndNearerMarkersHideWhatIsBehindThem) {
  const CameraModel camera(small_intrinsics(false));
  FrameRenderer renderer(noiseless());
  cv::Mat image;
  RenderScene scene = tip_scene(translation(0.0, 0.0, 0.8));
  const Vec2 at = camera.project(Vec3(0.0, 0.0, 0.8));
  // Fully hidden by a finger-like polygon.
  scene.occluders.push_back(ImageOccluder{{Vec2(at.x() - 6, at.y() - 6), Vec2(at.x() + 6, at.y() - 6),
                                           Vec2(at.x() + 6, at.y() + 6), Vec2(at.x() - 6, at.y() + 6)}, 10.0});
  const RenderTruth hidden = renderer.render(camera, Eigen::Isometry3d::Identity(), scene, 0.0, 0, 0, image);
  EXPECT_NEAR(hidden.markers[0].visible_fraction, 0.0, 1e-12);
  EXPECT_TRUE(hidden.markers[0].in_image);
  EXPECT_EQ(image.at<unsigned char>(static_cast<int>(at.y()), static_cast<int>(at.x())), 10);
  // Left half hidden.
  scene.occluders[0].polygon = {Vec2(at.x() - 8, at.y() - 8), Vec2(at.x(), at.y() - 8), Vec2(at.x(), at.y() + 8),
                                Vec2(at.x() - 8, at.y() + 8)};
  EXPECT_NEAR(renderer.render(camera, Eigen::Isometry3d::Identity(), scene, 0.0, 0, 0, image).markers[0].visible_fraction, 0.5, 0.05);
  // A nearer sphere on the same line of sight hides a farther one. visible_fraction multiplies the coverages
  // per pixel as independent area fractions, which leaves ≈ 3 % of the hidden sphere "visible" in the edge
  // pixels.
  RenderScene two;
  two.tool.markers = {SphereMarker{"far", Vec3(0, 0, 0), 0.004, 220.0}, SphereMarker{"near", Vec3(0, 0, -0.1), 0.005, 50.0}};
  two.T_world_tool = constant_twist_motion(translation(0.0, 0.0, 0.8), 0.0, Vec3::Zero(), Vec3::Zero());
  const RenderTruth stacked = renderer.render(camera, Eigen::Isometry3d::Identity(), two, 0.0, 0, 0, image);
  EXPECT_LT(stacked.markers[0].visible_fraction, 0.05);
  EXPECT_NEAR(stacked.markers[1].visible_fraction, 1.0, 1e-12);
  EXPECT_LE(image.at<unsigned char>(static_cast<int>(std::lround(at.y())), static_cast<int>(std::lround(at.x()))), 51);
}

TEST(RenderFrame, MarkerOutOfViewOrBehindLeavesTheBackground) {
  const CameraModel camera(small_intrinsics(false));
  FrameRenderer renderer(noiseless());
  cv::Mat image;
  const RenderTruth beside = renderer.render(camera, Eigen::Isometry3d::Identity(), tip_scene(translation(0.5, 0.0, 0.8)), 0.0, 0, 0, image);
  EXPECT_TRUE(beside.markers[0].in_front);
  EXPECT_FALSE(beside.markers[0].in_image);
  EXPECT_TRUE(beside.markers[0].roi.empty());
  double lo = 0, hi = 0;
  cv::minMaxLoc(image, &lo, &hi);
  EXPECT_EQ(lo, 20.0);
  EXPECT_EQ(hi, 20.0);
  const RenderTruth behind = renderer.render(camera, Eigen::Isometry3d::Identity(), tip_scene(translation(0.0, 0.0, -0.8)), 0.0, 0, 0, image);
  EXPECT_FALSE(behind.markers[0].in_front);
  EXPECT_FALSE(behind.markers[0].in_image);
  EXPECT_TRUE(std::isnan(behind.markers[0].pixel.x()));
  cv::minMaxLoc(image, &lo, &hi);
  EXPECT_EQ(hi, 20.0);
}

// Noise model: var = L/g + σ_r² = 20/50 + 1 → σ = 1.183 DN on the 20 DN background, plus rounding (1/12 DN²):
// σ = 1.218 DN. 12 000 background pixels estimate it to ±0.7 %, so ±5 % tolerates only a wrong model.
TEST(RenderFrame, NoiseIsShotPlusReadNoiseAndRoiModeConfinesIt) {
  const CameraModel camera(small_intrinsics(false));
  RenderOptions options;
  FrameRenderer full(options);
  cv::Mat image;
  const RenderTruth truth = full.render(camera, Eigen::Isometry3d::Identity(), tip_scene(translation(0.0, 0.0, 0.8)), 0.0, 0, 0, image);
  cv::Mat mask(image.size(), CV_8U, cv::Scalar(255));
  mask(truth.markers[0].roi).setTo(0);
  cv::Scalar mean, stddev;
  cv::meanStdDev(image, mean, stddev, mask);
  EXPECT_NEAR(mean[0], 20.0, 0.05);
  EXPECT_NEAR(stddev[0], std::sqrt(20.0 / 50.0 + 1.0 + 1.0 / 12.0), 0.05 * 1.218);

  options.noise_outside_rois = false;
  options.roi_noise_margin_px = 12;
  FrameRenderer roi(options);
  const RenderTruth t2 = roi.render(camera, Eigen::Isometry3d::Identity(), tip_scene(translation(0.0, 0.0, 0.8)), 0.0, 0, 0, image);
  const cv::Rect noisy = cv::Rect(t2.markers[0].roi.x - 12, t2.markers[0].roi.y - 12, t2.markers[0].roi.width + 24,
                                  t2.markers[0].roi.height + 24) & cv::Rect(0, 0, image.cols, image.rows);
  cv::Mat outside(image.size(), CV_8U, cv::Scalar(255));
  outside(noisy).setTo(0);
  double lo = 0, hi = 0;
  cv::minMaxLoc(image, &lo, &hi, nullptr, nullptr, outside);
  EXPECT_EQ(lo, 20.0);
  EXPECT_EQ(hi, 20.0);
  cv::Mat ring(image.size(), CV_8U, cv::Scalar(0));
  ring(noisy).setTo(255);
  ring(t2.markers[0].roi).setTo(0);
  cv::meanStdDev(image, mean, stddev, ring);
  EXPECT_GT(stddev[0], 1.0);
}

TEST(RenderFrame, OptionsAreValidatedNamingTheField) {
  RenderOptions o;
  o.exposure.subframes = 0;
  try {
    FrameRenderer r(o);
    FAIL() << "subframes = 0 accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("subframes"), std::string::npos);
  }
  o = RenderOptions{};
  o.sensor.defocus_sigma_px = -1;
  EXPECT_THROW(FrameRenderer{o}, std::invalid_argument);
  o = RenderOptions{};
  o.roi_noise_margin_px = -1;
  EXPECT_THROW(FrameRenderer{o}, std::invalid_argument);
}

}  // namespace
}  // namespace tiptrack::vision
