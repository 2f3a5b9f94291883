// Rig calibration accuracy on the thesis rig: joint calibration from checkerboards waved in front of the
// four cameras (calib_synthetic_rig.hpp), world = the registration board pose seen by all cameras, registered to
// the navigation frame by that board's known pose (calib_rig.hpp).
//  - NoisyTruthCornersMeetTheAcceptance: corner source (b), the renderer's exact corners + N(0, 0.2 px) per
//    coordinate, the spec's noise; focal lengths within 0.3 %, camera centres within 2 mm (navigation frame),
//    held-out board corners triangulated (N-view) within 0.5 mm RMS as far as the calibration is concerned.
//  - RenderedBoardsAreDetectedToAFractionOfAPixel: corner source (a) on a short session, the detected corners
//    in the rendered 8-bit images against the renderer's truth. The full run of (a) through the calibration
//    takes ≈ 10 s of CPU and lives in tools/bench/bench_rig_calibration.cpp (figures in docs/calibration.md).
#include "tiptrack/vision/calib_detect.hpp"
#include "tiptrack/vision/calib_rig.hpp"
#include "tiptrack/vision/calib_rig_accuracy.hpp"
#include "tiptrack/vision/calib_synthetic_rig.hpp"
#include "tiptrack/vision/thesis_rig.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace tv = tiptrack::vision;
using tiptrack::CameraRig;
using tiptrack::Vec2;
using tiptrack::Vec3;

namespace {

constexpr double kCornerNoisePx = 0.2;

tv::BoardWave thesis_wave(const CameraRig& rig, const tv::BoardWaveOptions& options) {
  return tv::wave_board(rig, tv::image_centre_meeting_point(rig), tv::CheckerboardTarget{}, options);
}

tv::RigCalibrationOptions thesis_model() {
  // The thesis' 4-coefficient lens model (Table 3: k1, k2, p1, p2; Bouguet's toolbox default): k3 held at 0.
  tv::RigCalibrationOptions options;
  options.single.fix_k3 = true;
  options.bundle.fix_k3 = true;
  return options;
}

}  // namespace

TEST(CalibRenderedRig, NoisyTruthCornersMeetTheAcceptance) {
  const CameraRig truth = tiptrack::thesis_rig();
  const tv::BoardWave wave = thesis_wave(truth, tv::BoardWaveOptions{});  // 150 poses, 100 registration frames

  // The session a person would record: some poses seen by all four cameras, many by subsets, every camera
  // with more than the thesis' 50 images (§3.3.2): the 2 mm need ≈ 65–120 views per camera of these 320×240
  // cameras (docs/calibration.md, Monte-Carlo).
  const std::vector<int> by_count = wave.calibration_views_by_camera_count(truth.size());
  EXPECT_GE(by_count[4], 10);
  EXPECT_GE(by_count[1] + by_count[2], 30);
  for (std::size_t c = 0; c < truth.size(); ++c) {
    int views = 0;
    for (int v = 0; v < wave.calibration_view_count; ++v) views += wave.seen[static_cast<std::size_t>(v)][c] ? 1 : 0;
    EXPECT_GE(views, 60) << truth.camera(c).name;
  }
  for (std::size_t c = 0; c < truth.size(); ++c) EXPECT_TRUE(wave.seen[0][c]) << "registration view, camera " << c;

  const std::vector<tv::BoardObservation> observations = tv::noisy_truth_observations(truth, wave, kCornerNoisePx, 7);
  const tv::WaveCalibration result = tv::calibrate_and_assess(truth, wave, observations, thesis_model(), kCornerNoisePx);
  const tv::BundleResult& bundle = result.calibration.bundle;
  ASSERT_TRUE(bundle.converged) << bundle.report;
  ASSERT_TRUE(bundle.covariance_ok);
  EXPECT_EQ(result.calibration.reference_view, wave.registration_view);
  EXPECT_NEAR(std::sqrt(bundle.variance_factor), kCornerNoisePx, 0.01);

  const tv::RigAccuracy& a = result.accuracy;
  for (const tv::CameraAccuracy& camera : a.cameras) {
    std::printf("[ %s ] fx %+.4f %% (σ %.4f px), fy %+.4f %% (σ %.4f px), centre error %.3f mm (σ %.3f %.3f %.3f mm)\n",
                camera.name.c_str(), 100 * camera.fx_error_rel, camera.fx_sigma_px, 100 * camera.fy_error_rel,
                camera.fy_sigma_px, 1e3 * camera.centre_error_m(), 1e3 * camera.centre_sigma_world_m.x(),
                1e3 * camera.centre_sigma_world_m.y(), 1e3 * camera.centre_sigma_world_m.z());
    // The bundle's σ describe the errors (a 4σ bound over 20 numbers).
    EXPECT_LT(std::abs(camera.fx_error_px), 4.0 * camera.fx_sigma_px) << camera.name;
    EXPECT_LT(std::abs(camera.fy_error_px), 4.0 * camera.fy_sigma_px) << camera.name;
    for (int axis = 0; axis < 3; ++axis)
      EXPECT_LT(std::abs(camera.centre_error_world_m(axis)), 4.0 * camera.centre_sigma_world_m(axis)) << camera.name;
  }
  std::printf("[ figures ] worst focal error %.4f %%, worst camera-centre error %.3f mm; held-out corners (%d): "
              "calibration alone %.3f mm RMS, measured %.3f mm RMS, noise floor %.3f mm RMS (predicted %.3f mm)\n",
              100 * a.worst_focal_rel, 1e3 * a.worst_centre_m, a.held_out.points, 1e3 * a.held_out_calibration.rms_m,
              1e3 * a.held_out.rms_m, 1e3 * a.held_out_noise_floor.rms_m, 1e3 * a.held_out_noise_floor.predicted_rms_m);
  EXPECT_LT(a.worst_focal_rel, 0.003);  // acceptance: 0.3 %
  EXPECT_LT(a.worst_centre_m, 0.002);   // acceptance: 2 mm
  ASSERT_GE(a.held_out.points, 8 * 56);
  // Acceptance "triangulated corners within 0.5 mm RMS": the calibration's share of the triangulation error. A
  // single frame's 0.2 px corners put the N-view noise floor itself at ≈ 1–3 mm on this rig (320×240, f ≈ 200
  // px, ≈ 0.9 m): measured and floor are compared below, the floor against its prediction.
  EXPECT_LT(a.held_out_calibration.rms_m, 0.0005);
  EXPECT_LT(a.held_out.rms_m * a.held_out.rms_m - a.held_out_noise_floor.rms_m * a.held_out_noise_floor.rms_m,
            0.0005 * 0.0005);
  EXPECT_NEAR(a.held_out_noise_floor.rms_m, a.held_out_noise_floor.predicted_rms_m,
              0.15 * a.held_out_noise_floor.predicted_rms_m);
}

TEST(CalibRenderedRig, RenderedBoardsAreDetectedToAFractionOfAPixel) {
  const CameraRig truth = tiptrack::thesis_rig();
  tv::BoardWaveOptions options;
  options.calibration_poses = 14;
  options.held_out_poses = 0;
  options.registration_frames = 1;
  options.seed = 3;
  const tv::BoardWave wave = thesis_wave(truth, options);
  const std::vector<tv::RenderedBoardImage> images = tv::render_board_wave(truth, wave, tv::RenderOptions{}, false);
  ASSERT_GE(images.size(), 30u);
  const tv::DetectedBoardObservations detected = tv::detect_board_wave(images, wave);
  std::printf("[ figures ] %zu images: %zu detected (%d by the sector-based pass, %d reordered), %zu missed; corner "
              "error %.4f px RMS per coordinate, mean (%+.4f, %+.4f), max %.3f px\n",
              images.size(), detected.observations.size(), detected.sector_based, detected.reordered,
              detected.missed.size(), detected.errors.rms_px, detected.errors.mean_px.x(), detected.errors.mean_px.y(),
              detected.errors.max_px);
  // Nearly every board in view is found, none with a wrong grid or order, and the corners are far better than
  // the 0.2 px of the spec (what is left is mostly the renderer's 3×3 anti-aliasing and cornerSubPix's bias).
  EXPECT_LE(detected.missed.size(), images.size() / 10);
  EXPECT_EQ(detected.gross, 0);
  EXPECT_EQ(detected.extra, 0);
  EXPECT_EQ(detected.errors.images, static_cast<int>(detected.observations.size()));
  EXPECT_LT(detected.errors.rms_px, 0.1);
  EXPECT_LT(detected.errors.mean_px.norm(), 0.01);
  EXPECT_LT(detected.errors.max_px, 0.6);
}

TEST(CalibRenderedRig, CornerZeroStaysAtTheDarkCornerSquareWhateverTheBoardTurn) {
  // The board turned in its own plane by 0, 90, 180 and 270 degrees in front of camera 3 of the thesis rig:
  // the detector must report corner 0 where the renderer's corner 0 is (calib_detect.hpp, order rules).
  const CameraRig truth = tiptrack::thesis_rig();
  tv::CheckerboardTarget board;
  tv::BoardWaveOptions options;
  const Eigen::Isometry3d upright = tv::registration_board_pose(truth, board, tv::image_centre_meeting_point(truth), options);
  const Vec3 centre = upright * Vec3(3.5 * board.square_m, 3.0 * board.square_m, 0.0);
  tv::FrameRenderer renderer;
  tv::RenderScene scene;
  for (int quarter = 0; quarter < 4; ++quarter) {
    Eigen::Isometry3d pose = upright;
    pose.prerotate(Eigen::AngleAxisd(quarter * M_PI / 2, upright.linear().col(2)));
    pose.translation() = centre - pose.linear() * Vec3(3.5 * board.square_m, 3.0 * board.square_m, 0.0);
    board.T_world_board = pose;
    scene.board = board;
    cv::Mat image;
    const tv::RenderTruth& t = renderer.render(truth.camera(2).model, truth.camera(2).T_world_cam, scene, 0.0, 0, 2, image);
    const tv::CornerDetection detection = tv::detect_chessboard(image, board.inner_corners());
    ASSERT_TRUE(detection.found) << "turned by " << 90 * quarter << " deg: " << detection.reason;
    for (Eigen::Index k = 0; k < detection.corners.rows(); ++k)
      ASSERT_LT((Vec2(detection.corners.row(k).transpose()) - t.board_corners[static_cast<std::size_t>(k)]).norm(), 0.5)
          << "turned by " << 90 * quarter << " deg, corner " << k;
  }
}

TEST(CalibRenderedRig, BoardSquaresBorderAndBackgroundHaveTheirRadiance) {
  // No noise, no defocus: square (1, 1) (between inner corners 0, 1, cols, cols + 1) is dark, its neighbour
  // light, the border beyond corner 0 light and the far background flat (render_scene.hpp's convention).
  const CameraRig truth = tiptrack::thesis_rig();
  tv::CheckerboardTarget board;
  board.T_world_board =
      tv::registration_board_pose(truth, board, tv::image_centre_meeting_point(truth), tv::BoardWaveOptions{});
  tv::RenderOptions options;
  options.sensor.noise = false;
  options.sensor.defocus_sigma_px = 0.0;
  tv::FrameRenderer renderer(options);
  tv::RenderScene scene;
  scene.board = board;
  cv::Mat image;
  const tv::RenderTruth& t =
      renderer.render(truth.camera(1).model, truth.camera(1).T_world_cam, scene, 0.0, 0, 1, image);
  const int cols = board.inner_corners().inner_cols;
  const auto pixel_at = [&](const Vec2& p) {
    return static_cast<int>(
        image.at<unsigned char>(static_cast<int>(std::lround(p.y())), static_cast<int>(std::lround(p.x()))));
  };
  const auto square_centre = [&](int k) {  // centre of the square between corners k, k + 1, k + cols, k + cols + 1
    const auto& c = t.board_corners;
    return Vec2(0.25 * (c[k] + c[k + 1] + c[k + cols] + c[k + cols + 1]));
  };
  const double out = -board.square_m - 0.5 * board.border_m;
  const Vec3 in_border = board.T_world_board * Vec3(out, out, 0.0);
  const Vec2 first_square = square_centre(0), second_square = square_centre(1);
  EXPECT_EQ(pixel_at(first_square), 30);
  EXPECT_EQ(pixel_at(second_square), 200);
  EXPECT_EQ(pixel_at(truth.project(1, in_border)), 200);
  EXPECT_EQ(image.at<unsigned char>(2, 2), 20);  // image corner: off the board
}

TEST(CalibRenderedRig, BoardImageDoesNotDependOnWhatTheRendererDrewBefore) {
  // The renderer keeps the undistorted pixel grid of the last camera; switching cameras must not leak it.
  const CameraRig truth = tiptrack::thesis_rig();
  tv::CheckerboardTarget board;
  board.T_world_board =
      tv::registration_board_pose(truth, board, tv::image_centre_meeting_point(truth), tv::BoardWaveOptions{});
  tv::RenderScene scene;
  scene.board = board;
  tv::FrameRenderer reused;
  cv::Mat first, second, again;
  reused.render(truth.camera(0).model, truth.camera(0).T_world_cam, scene, 0.0, 5, 0, first);
  reused.render(truth.camera(3).model, truth.camera(3).T_world_cam, scene, 0.0, 5, 3, second);
  reused.render(truth.camera(0).model, truth.camera(0).T_world_cam, scene, 0.0, 5, 0, again);
  for (int c : {0, 3}) {
    tv::FrameRenderer fresh;
    cv::Mat reference;
    fresh.render(truth.camera(static_cast<std::size_t>(c)).model, truth.camera(static_cast<std::size_t>(c)).T_world_cam,
                 scene, 0.0, 5, c, reference);
    EXPECT_EQ(cv::norm(reference, c == 0 ? again : second, cv::NORM_INF), 0.0) << "camera " << c;
  }
  EXPECT_EQ(cv::norm(first, again, cv::NORM_INF), 0.0);
}

TEST(CalibRenderedRig, CalibrationNeedsEnoughViewsAndAWorldViewSeenByAll) {
  const CameraRig truth = tiptrack::thesis_rig();
  tv::BoardWaveOptions options;
  options.calibration_poses = 30;
  options.held_out_poses = 0;
  options.registration_frames = 1;
  const tv::BoardWave wave = thesis_wave(truth, options);
  const std::vector<tv::BoardObservation> all = tv::noisy_truth_observations(truth, wave, kCornerNoisePx, 1);
  const std::vector<tv::ImageSize> sizes(truth.size(), tv::ImageSize{320, 240});
  // World view 0 not seen by camera 2.
  std::vector<tv::BoardObservation> without;
  for (const auto& obs : all)
    if (!(obs.view == 0 && obs.camera == 2)) without.push_back(obs);
  tv::RigCalibrationOptions calibration_options = thesis_model();
  calibration_options.reference_view = 0;
  EXPECT_THROW(tv::calibrate_rig(wave.board.inner_corners(), sizes, wave.view_count(), without, calibration_options),
               std::invalid_argument);
  // A camera with only two views.
  std::vector<tv::BoardObservation> sparse;
  int camera0 = 0;
  for (const auto& obs : all)
    if (obs.camera != 0 || camera0++ < 2) sparse.push_back(obs);
  EXPECT_THROW(tv::calibrate_rig(wave.board.inner_corners(), sizes, wave.view_count(), sparse, thesis_model()),
               std::invalid_argument);
}
