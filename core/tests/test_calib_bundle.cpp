// Joint bundle adjustment on synthetic observations of a 4-camera semicircle rig (rig calibration accuracy,
// observation-level: exact projections of known corners + 0.2 px Gaussian noise; the image renderer is
// tested separately). Pipeline as in production: single-camera Zhang → initial rig → joint BA.
#include "tiptrack/vision/calib_bundle.hpp"
#include "tiptrack/vision/calib_projection.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace tv = tiptrack::vision;
using Eigen::Isometry3d;
using Eigen::Vector3d;

namespace {

constexpr double kNoisePx = 0.2;
constexpr std::size_t kBoardPoses = 40;  // the thesis took 50 images per camera (§3.3.2)

struct SyntheticRig {
  tv::ChessboardSpec board{7, 8, 0.05};  // 8×9 squares of 50 mm (thesis §3.3.2)
  std::vector<tv::RigCameraEstimate> truth;  // T_world_cam in the table frame
  std::vector<Isometry3d> T_table_board;
  std::vector<tv::BoardObservation> observations;
};

Isometry3d look_at(const Vector3d& centre, const Vector3d& target) {
  const Vector3d z = (target - centre).normalized();
  const Vector3d x = z.cross(Vector3d::UnitZ()).normalized();  // horizontal image rows
  const Vector3d y = z.cross(x);
  Isometry3d pose = Isometry3d::Identity();
  pose.linear().col(0) = x;
  pose.linear().col(1) = y;
  pose.linear().col(2) = z;
  pose.translation() = centre;
  return pose;
}

bool project(const tv::RigCameraEstimate& camera, const Vector3d& point_world, Eigen::Vector2d& pixel) {
  const Vector3d point_cam = camera.T_world_cam.inverse() * point_world;
  if (point_cam.z() <= 0.1) return false;
  const double intr[9] = {camera.K(0, 0), camera.K(1, 1), camera.K(0, 2), camera.K(1, 2), camera.D(0),
                          camera.D(1),    camera.D(2),    camera.D(3),    camera.D(4)};
  tv::project_opencv(intr, point_cam.data(), pixel.data());
  return pixel.x() >= 5 && pixel.y() >= 5 && pixel.x() < camera.width - 5 && pixel.y() < camera.height - 5;
}

// Four cameras on a 135° arc of radius 0.8 m, 0.7 m above the table, aimed at the workspace centre; 40 board
// poses tilted up to ±46° about the workspace centre. Table frame: z up.
SyntheticRig make_rig(std::uint64_t seed) {
  SyntheticRig rig;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  std::normal_distribution<double> noise(0.0, kNoisePx);
  for (int c = 0; c < 4; ++c) {
    const double azimuth = (-67.5 + 45.0 * c) * M_PI / 180.0;
    tv::RigCameraEstimate camera;
    camera.width = 640;
    camera.height = 480;
    camera.K << 520 + 8 * c, 0, 318 + 3 * c, 0, 517 + 6 * c, 242 - 2 * c, 0, 0, 1;
    camera.D << -0.28 + 0.01 * c, 0.09, 0.001, -0.0008, 0.0;
    camera.T_world_cam = look_at(Vector3d(0.8 * std::cos(azimuth), 0.8 * std::sin(azimuth), 0.7), Vector3d::Zero());
    rig.truth.push_back(camera);
  }
  const Vector3d half_board(0.5 * 6 * 0.05, 0.5 * 7 * 0.05, 0.0);
  const tv::ObjectPoints corners = rig.board.object_points();
  while (rig.T_table_board.size() < kBoardPoses) {
    // Board z (into the board) points down, so the printed side faces the cameras above.
    const Eigen::Matrix3d flip = Eigen::AngleAxisd(M_PI, Vector3d::UnitX()).toRotationMatrix();
    const Eigen::Matrix3d tilt = (Eigen::AngleAxisd(0.8 * unit(rng), Vector3d::UnitX()) *
                                  Eigen::AngleAxisd(0.8 * unit(rng), Vector3d::UnitY()) *
                                  Eigen::AngleAxisd(M_PI * unit(rng), Vector3d::UnitZ()))
                                     .toRotationMatrix();
    Isometry3d pose = Isometry3d::Identity();
    pose.linear() = tilt * flip;
    pose.translation() = Vector3d(0.25 * unit(rng), 0.25 * unit(rng), 0.15 * unit(rng)) - pose.linear() * half_board;
    const int view = static_cast<int>(rig.T_table_board.size());
    std::vector<tv::BoardObservation> seen;
    for (int c = 0; c < 4; ++c) {
      tv::BoardObservation obs{c, view, tv::ImagePoints(corners.rows(), 2)};
      bool all_visible = true;
      for (Eigen::Index k = 0; k < corners.rows() && all_visible; ++k) {
        Eigen::Vector2d pixel;
        all_visible = project(rig.truth[static_cast<std::size_t>(c)], pose * Vector3d(corners.row(k).transpose()), pixel);
        obs.corners.row(k) << pixel.x() + noise(rng), pixel.y() + noise(rng);
      }
      // The printed side must face the camera (a real detector cannot see the board from behind).
      const Vector3d to_camera = rig.truth[static_cast<std::size_t>(c)].T_world_cam.translation() - pose.translation();
      if (all_visible && to_camera.dot(-pose.linear().col(2)) > 0.2 * to_camera.norm()) seen.push_back(obs);
    }
    // The first pose must be seen by all four cameras (it defines the world); the rest by at least one (as the thesis, which also calibrated each camera alone).
    if (seen.size() < (rig.T_table_board.empty() ? 4u : 1u)) continue;
    rig.T_table_board.push_back(pose);
    for (auto& obs : seen) rig.observations.push_back(obs);
  }
  return rig;
}

}  // namespace

TEST(CalibBundle, RecoversFourCameraRigFromNoisyCorners) {
  const SyntheticRig rig = make_rig(42);
  const int view_count = static_cast<int>(rig.T_table_board.size());
  std::vector<tv::SingleCalibration> singles;
  std::vector<std::vector<int>> view_of(4);
  for (int c = 0; c < 4; ++c) {
    std::vector<tv::ImagePoints> views;
    for (const auto& obs : rig.observations)
      if (obs.camera == c) {
        views.push_back(obs.corners);
        view_of[static_cast<std::size_t>(c)].push_back(obs.view);
      }
    ASSERT_GE(views.size(), 8u) << "camera " << c;
    // The thesis' 4-coefficient model (Table 3: k1, k2, p1, p2; Bouguet's toolbox default) — k3 held at 0.
    tv::SingleCalibrationOptions single_options;
    single_options.fix_k3 = true;
    singles.push_back(tv::calibrate_single_camera(views, rig.board, 640, 480, single_options));
  }
  const int reference = tv::choose_reference_view(singles, view_of, view_count);
  ASSERT_GE(reference, 0);
  const tv::RigInitialGuess guess = tv::initial_rig_from_single(singles, view_of, reference, view_count);
  tv::BundleOptions bundle_options;
  bundle_options.fix_k3 = true;
  const tv::BundleResult result = tv::bundle_adjust_rig(rig.board, guess, rig.observations, reference, bundle_options);
  ASSERT_TRUE(result.converged) << result.report;
  ASSERT_TRUE(result.covariance_ok);

  // Truth in the world frame of the reference board: T_world_cam = T_table_board_ref⁻¹ · T_table_cam.
  const Isometry3d T_board_table = rig.T_table_board[static_cast<std::size_t>(reference)].inverse();
  double worst_focal = 0.0, worst_centre = 0.0;
  for (int c = 0; c < 4; ++c) {
    const auto& est = result.cameras[static_cast<std::size_t>(c)];
    const auto& truth = rig.truth[static_cast<std::size_t>(c)];
    const auto& sigma = result.intrinsic_sigma[static_cast<std::size_t>(c)];
    for (int axis = 0; axis < 2; ++axis) {
      const double error = est.K(axis, axis) - truth.K(axis, axis);
      worst_focal = std::max(worst_focal, std::abs(error) / truth.K(axis, axis));
      EXPECT_LT(std::abs(error), 5.0 * sigma(axis)) << "camera " << c << " σ does not cover the focal error";
    }
    const Vector3d centre_truth = T_board_table * truth.T_world_cam.translation();
    const Vector3d centre_error = est.T_world_cam.translation() - centre_truth;
    worst_centre = std::max(worst_centre, centre_error.norm());
    const auto& pose_sigma = result.pose_sigma[static_cast<std::size_t>(c)];
    std::printf("[ camera %d ] fx err %+.3f px (σ %.3f), fy err %+.3f px (σ %.3f), centre err %.3f mm (σ %.3f %.3f %.3f)\n", c,
                est.K(0, 0) - truth.K(0, 0), sigma(0), est.K(1, 1) - truth.K(1, 1), sigma(1), 1e3 * centre_error.norm(),
                1e3 * pose_sigma(3), 1e3 * pose_sigma(4), 1e3 * pose_sigma(5));
    for (int axis = 0; axis < 3; ++axis)
      EXPECT_LT(std::abs(centre_error(axis)), 5.0 * pose_sigma(3 + axis) + 1e-5) << "camera " << c;
  }
  std::printf("[ figures ] worst focal error %.4f %%, worst camera-centre error %.3f mm, rms %.4f px\n",
              100.0 * worst_focal, 1e3 * worst_centre, result.rms_px);
  EXPECT_LT(worst_focal, 0.003);   // acceptance: 0.3 %
  EXPECT_LT(worst_centre, 0.002);  // acceptance: 2 mm
  // Residual RMS of pure 0.2 px noise per axis: sqrt(E‖e‖²) = 0.2·√2 ≈ 0.283 px, minus the fitted dof.
  EXPECT_NEAR(result.rms_px, kNoisePx * std::sqrt(2.0), 0.03);
  EXPECT_NEAR(std::sqrt(result.variance_factor), kNoisePx, 0.02);
  EXPECT_EQ(result.view_residuals.size(), rig.observations.size());
}

TEST(CalibBundle, RejectsCameraWithoutReferenceView) {
  const SyntheticRig rig = make_rig(3);
  tv::RigInitialGuess guess;
  guess.cameras = rig.truth;
  guess.T_world_board = rig.T_table_board;
  std::vector<tv::BoardObservation> observations;
  for (const auto& obs : rig.observations)
    if (!(obs.camera == 2 && obs.view == 0)) observations.push_back(obs);
  EXPECT_THROW(tv::bundle_adjust_rig(rig.board, guess, observations, 0), std::invalid_argument);
}
