#include "tiptrack/vision/calib_synthetic_rig.hpp"

#include "tiptrack/vision/calib_detect.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>

namespace tiptrack::vision {
namespace {

Vec3 mean_camera_centre(const CameraRig& rig) {
  Vec3 sum = Vec3::Zero();
  for (const RigCamera& camera : rig.cameras()) sum += camera.centre();
  return sum / static_cast<double>(rig.size());
}

/// Centre of the inner-corner grid in board coordinates.
Vec3 grid_centre(const CheckerboardTarget& board) {
  const ChessboardSpec spec = board.inner_corners();
  return Vec3(0.5 * (spec.inner_cols - 1) * spec.square_m, 0.5 * (spec.inner_rows - 1) * spec.square_m, 0.0);
}

/// Board pose whose grid centre is at `centre`, printed side facing along `normal` (unit, world), rows as
/// horizontal as the normal allows with y (down a column) pointing downwards, then turned by `roll` about the
/// normal. Board z (into the board) = −normal.
Eigen::Isometry3d board_pose(const CheckerboardTarget& board, const Vec3& centre, const Vec3& normal, double roll) {
  const Vec3 z = -normal;
  Vec3 x = Vec3::UnitZ().cross(z);
  if (x.norm() < 1e-6) x = Vec3::UnitX();  // board horizontal: any row direction
  x.normalize();
  Vec3 y = z.cross(x);
  if (y.z() > 0.0) {  // y down a column should point down, as a board held upright
    x = -x;
    y = -y;
  }
  Mat3 R;
  R.col(0) = x;
  R.col(1) = y;
  R.col(2) = z;
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() = Eigen::AngleAxisd(roll, normal).toRotationMatrix() * R;
  pose.translation() = centre - pose.linear() * grid_centre(board);
  return pose;
}

}  // namespace

std::vector<int> BoardWave::calibration_views_by_camera_count(std::size_t camera_count) const {
  std::vector<int> histogram(camera_count + 1, 0);
  for (int v = 0; v < calibration_view_count; ++v)
    ++histogram[static_cast<std::size_t>(std::count(seen[static_cast<std::size_t>(v)].begin(),
                                                    seen[static_cast<std::size_t>(v)].end(), true))];
  return histogram;
}

Vec3 image_centre_meeting_point(const CameraRig& rig) {
  // Minimise Σ |(I − d dᵀ)(X − C)|² over X: Σ(I − d dᵀ) X = Σ(I − d dᵀ) C, d the ray through the image centre.
  Mat3 normal = Mat3::Zero();
  Vec3 rhs = Vec3::Zero();
  for (const RigCamera& camera : rig.cameras()) {
    const CameraIntrinsics& k = camera.model.intrinsics();
    const Vec3 d = camera.T_world_cam.linear() * camera.model.unproject(Vec2(0.5 * (k.width - 1), 0.5 * (k.height - 1)));
    const Mat3 projector = Mat3::Identity() - d * d.transpose();
    normal += projector;
    rhs += projector * camera.centre();
  }
  return normal.ldlt().solve(rhs);
}

double board_outline_margin_px(const CameraRig& rig, std::size_t camera, const CheckerboardTarget& board,
                               const Eigen::Isometry3d& T_world_board) {
  const RigCamera& cam = rig.camera(camera);
  const CameraIntrinsics& k = cam.model.intrinsics();
  const double s = board.square_m;
  const double x0 = -s - board.border_m, y0 = -s - board.border_m;
  const double x1 = (board.squares_cols - 1) * s + board.border_m, y1 = (board.squares_rows - 1) * s + board.border_m;
  const int steps_x = static_cast<int>(std::ceil((x1 - x0) / (0.5 * s)));
  const int steps_y = static_cast<int>(std::ceil((y1 - y0) / (0.5 * s)));
  double margin = std::numeric_limits<double>::infinity();
  const auto visit = [&](double x, double y) {
    const Vec3 p = cam.to_camera(T_world_board * Vec3(x, y, 0.0));
    if (!(p.z() > 0.05) || (p.x() * p.x() + p.y() * p.y()) / (p.z() * p.z()) > cam.model.monotonic_radius_sq()) {
      margin = -std::numeric_limits<double>::infinity();
      return;
    }
    // Pixel centres at integers: the image spans [−0.5, W − 0.5] × [−0.5, H − 0.5].
    const Vec2 q = cam.model.project(p);
    margin = std::min({margin, q.x() + 0.5, k.width - 0.5 - q.x(), q.y() + 0.5, k.height - 0.5 - q.y()});
  };
  for (int i = 0; i <= steps_x; ++i) {
    visit(x0 + (x1 - x0) * i / steps_x, y0);
    visit(x0 + (x1 - x0) * i / steps_x, y1);
  }
  for (int j = 0; j <= steps_y; ++j) {
    visit(x0, y0 + (y1 - y0) * j / steps_y);
    visit(x1, y0 + (y1 - y0) * j / steps_y);
  }
  return margin;
}

bool camera_sees_whole_board(const CameraRig& rig, std::size_t camera, const CheckerboardTarget& board,
                             const Eigen::Isometry3d& T_world_board, const BoardWaveOptions& options) {
  // Printed side towards the camera.
  const Vec3 centre = T_world_board * grid_centre(board);
  const Vec3 to_camera = (rig.camera(camera).centre() - centre).normalized();
  const Vec3 printed_normal = -T_world_board.linear().col(2);
  if (printed_normal.dot(to_camera) < options.min_facing_cos) return false;
  // Outline of squares and border inside the image.
  if (!(board_outline_margin_px(rig, camera, board, T_world_board) >= options.margin_px)) return false;
  // Corners far enough apart for a detector.
  const ChessboardSpec spec = board.inner_corners();
  const ObjectPoints corners = spec.object_points();
  std::vector<Vec2> pixels(static_cast<std::size_t>(corners.rows()));
  for (Eigen::Index k = 0; k < corners.rows(); ++k)
    pixels[static_cast<std::size_t>(k)] = rig.project(camera, T_world_board * Vec3(corners.row(k).transpose()));
  for (int row = 0; row < spec.inner_rows; ++row)
    for (int col = 0; col < spec.inner_cols; ++col) {
      const std::size_t k = static_cast<std::size_t>(row * spec.inner_cols + col);
      if (col + 1 < spec.inner_cols && (pixels[k + 1] - pixels[k]).norm() < options.min_corner_spacing_px) return false;
      if (row + 1 < spec.inner_rows &&
          (pixels[k + static_cast<std::size_t>(spec.inner_cols)] - pixels[k]).norm() < options.min_corner_spacing_px)
        return false;
    }
  return true;
}

Eigen::Isometry3d registration_board_pose(const CameraRig& rig, const CheckerboardTarget& board, const Vec3& near_world,
                                          const BoardWaveOptions& options) {
  // Grid search for the holder position, ±0.2 m around near_world in steps of 2 cm: every camera must see the
  // whole board; the best position has the largest smallest outline margin over the cameras.
  const Vec3 rig_centre = mean_camera_centre(rig);
  Eigen::Isometry3d best = Eigen::Isometry3d::Identity();
  double best_margin = -std::numeric_limits<double>::infinity();
  constexpr int kSteps = 10;
  constexpr double kStep = 0.02;
  for (int i = -kSteps; i <= kSteps; ++i)
    for (int j = -kSteps; j <= kSteps; ++j)
      for (int l = -kSteps; l <= kSteps; ++l) {
        const Vec3 centre = near_world + kStep * Vec3(i, j, l);
        const Eigen::Isometry3d pose = board_pose(board, centre, (rig_centre - centre).normalized(), 0.0);
        double margin = std::numeric_limits<double>::infinity();
        for (std::size_t c = 0; c < rig.size() && margin > best_margin; ++c)
          margin = camera_sees_whole_board(rig, c, board, pose, options)
                       ? std::min(margin, board_outline_margin_px(rig, c, board, pose))
                       : -std::numeric_limits<double>::infinity();
        if (margin > best_margin) {
          best_margin = margin;
          best = pose;
        }
      }
  if (!std::isfinite(best_margin))
    throw std::invalid_argument("registration_board_pose: no holder position within 0.2 m of the given point lets "
                                "every camera see the whole board (min_facing_cos, margin_px or "
                                "min_corner_spacing_px too strict?)");
  return best;
}

BoardWave wave_board(const CameraRig& rig, const Vec3& workspace_centre, const CheckerboardTarget& board,
                     const BoardWaveOptions& options) {
  board.validate();
  if (rig.size() == 0) throw std::invalid_argument("wave_board: the rig has no camera");
  if (options.calibration_poses < 0) throw std::invalid_argument("wave_board: calibration_poses must be >= 0");
  if (options.held_out_poses < 0) throw std::invalid_argument("wave_board: held_out_poses must be >= 0");
  if (options.registration_frames < 1) throw std::invalid_argument("wave_board: registration_frames must be >= 1");
  if (!(options.rig_pose_fraction >= 0.0 && options.rig_pose_fraction <= 1.0))
    throw std::invalid_argument("wave_board: rig_pose_fraction must be in [0, 1]");
  if (!(options.camera_distance_min_m > 0.0 && options.camera_distance_max_m >= options.camera_distance_min_m))
    throw std::invalid_argument("wave_board: need 0 < camera_distance_min_m <= camera_distance_max_m");
  if (!(options.camera_field_fraction > 0.0 && options.camera_field_fraction <= 1.0))
    throw std::invalid_argument("wave_board: camera_field_fraction must be in (0, 1]");
  BoardWave wave;
  wave.board = board;
  wave.registration_frames = options.registration_frames;
  const auto seen_by = [&](const Eigen::Isometry3d& pose) {
    std::vector<bool> seen(rig.size());
    for (std::size_t c = 0; c < rig.size(); ++c) seen[c] = camera_sees_whole_board(rig, c, board, pose, options);
    return seen;
  };
  const Eigen::Isometry3d registration = registration_board_pose(rig, board, workspace_centre, options);
  wave.T_world_board.push_back(registration);
  wave.seen.push_back(seen_by(registration));

  std::mt19937_64 rng(options.seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::normal_distribution<double> normal(0.0, 1.0);
  const Vec3 rig_centre = mean_camera_centre(rig);
  int attempts = 0;
  // Camera poses go to the camera that has seen the fewest poses so far (ties: lowest index).
  std::vector<int> views_seen(rig.size(), 0);
  const auto neediest_camera = [&]() {
    return static_cast<std::size_t>(std::min_element(views_seen.begin(), views_seen.end()) - views_seen.begin());
  };
  std::size_t next_camera = neediest_camera();
  const auto draw = [&](int min_cameras) {
    while (attempts++ < options.max_attempts) {
      Vec3 centre, aim;
      const bool rig_pose = unit(rng) < options.rig_pose_fraction;
      if (rig_pose) {
        const double radius = options.position_radius_m * std::sqrt(unit(rng));
        const double azimuth = 2.0 * M_PI * unit(rng);
        centre = workspace_centre + Vec3(radius * std::cos(azimuth), radius * std::sin(azimuth),
                                         options.height_range_m * (2.0 * unit(rng) - 1.0));
        aim = (rig_centre - centre).normalized();
      } else {
        const RigCamera& camera = rig.camera(next_camera);
        const CameraIntrinsics& k = camera.model.intrinsics();
        const double f = options.camera_field_fraction;
        const Vec2 pixel(0.5 * (k.width - 1) + f * k.width * (unit(rng) - 0.5),
                         0.5 * (k.height - 1) + f * k.height * (unit(rng) - 0.5));
        const double distance = options.camera_distance_min_m +
                                (options.camera_distance_max_m - options.camera_distance_min_m) * unit(rng);
        centre = camera.centre() + distance * (camera.T_world_cam.linear() * camera.model.unproject(pixel));
        aim = (camera.centre() - centre).normalized();
      }
      Vec3 axis(normal(rng), normal(rng), normal(rng));
      axis -= axis.dot(aim) * aim;
      const double tilt = options.max_tilt_rad * unit(rng);
      const Vec3 n = axis.norm() > 1e-9 ? Vec3(Eigen::AngleAxisd(tilt, axis.normalized()) * aim) : aim;
      const double roll = options.max_roll_rad * (2.0 * unit(rng) - 1.0);
      const Eigen::Isometry3d pose = board_pose(board, centre, n, roll);
      const std::vector<bool> seen = seen_by(pose);
      if (std::count(seen.begin(), seen.end(), true) >= min_cameras) {
        wave.T_world_board.push_back(pose);
        wave.seen.push_back(seen);
        for (std::size_t c = 0; c < rig.size(); ++c) views_seen[c] += seen[c] ? 1 : 0;
        next_camera = neediest_camera();
        return;
      }
    }
    throw std::invalid_argument("wave_board: no board pose seen by enough cameras within max_attempts = " +
                                std::to_string(options.max_attempts));
  };
  for (int k = 0; k < options.calibration_poses; ++k) draw(1);
  wave.calibration_view_count = wave.view_count();
  for (int k = 0; k < options.held_out_poses; ++k) draw(2);
  return wave;
}

std::vector<RenderedBoardImage> render_board_wave(const CameraRig& rig, const BoardWave& wave,
                                                  const RenderOptions& options, bool all_cameras) {
  FrameRenderer renderer(options);
  RenderScene scene;
  scene.board = wave.board;
  std::vector<RenderedBoardImage> images;
  // Camera by camera: the renderer keeps the undistorted pixel grid of the last camera.
  for (std::size_t c = 0; c < rig.size(); ++c) {
    for (int v = 0; v < wave.view_count(); ++v) {
      if (!all_cameras && !wave.seen[static_cast<std::size_t>(v)][c]) continue;
      scene.board->T_world_board = wave.T_world_board[static_cast<std::size_t>(v)];
      const int frames = v == wave.registration_view ? wave.registration_frames : 1;
      for (int f = 0; f < frames; ++f) {
        RenderedBoardImage rendered;
        rendered.view = v;
        rendered.camera = static_cast<int>(c);
        rendered.frame = f;
        const std::uint64_t frame_index = static_cast<std::uint64_t>(f == 0 ? v : wave.view_count() + f - 1);
        const RenderTruth& truth = renderer.render(rig.camera(c).model, rig.camera(c).T_world_cam, scene, 0.0,
                                                   frame_index, static_cast<int>(c), rendered.image);
        rendered.truth_corners = truth.board_corners;
        images.push_back(std::move(rendered));
      }
    }
  }
  return images;
}

DetectedBoardObservations detect_board_wave(const std::vector<RenderedBoardImage>& images, const BoardWave& wave) {
  const ChessboardSpec spec = wave.board.inner_corners();
  DetectedBoardObservations result;
  double sum_sq = 0.0;
  Vec2 sum = Vec2::Zero();
  for (const RenderedBoardImage& rendered : images) {
    const bool seen = wave.seen[static_cast<std::size_t>(rendered.view)][static_cast<std::size_t>(rendered.camera)];
    const CornerDetection detection = detect_chessboard(rendered.image, spec);
    if (!detection.found) {
      result.missed.push_back({rendered.view, rendered.camera, seen, detection.reason});
      continue;
    }
    result.observations.push_back(BoardObservation{rendered.camera, rendered.view, detection.corners});
    result.sector_based += detection.method == CornerDetection::Method::kSectorBased ? 1 : 0;
    result.reordered += detection.reordered ? 1 : 0;
    result.extra += seen ? 0 : 1;
    double image_sq = 0.0, image_max = 0.0;
    Vec2 image_sum = Vec2::Zero();
    for (Eigen::Index k = 0; k < detection.corners.rows(); ++k) {
      const Vec2 error = detection.corners.row(k).transpose() - rendered.truth_corners[static_cast<std::size_t>(k)];
      const double norm = std::isfinite(error.x()) && std::isfinite(error.y()) ? error.norm() : 1e300;
      image_sq += error.squaredNorm();
      image_sum += error;
      image_max = std::max(image_max, norm);
    }
    if (image_max > 2.0) {
      ++result.gross;
      continue;
    }
    ++result.errors.images;
    result.errors.corners += static_cast<int>(detection.corners.rows());
    sum_sq += image_sq;
    sum += image_sum;
    result.errors.max_px = std::max(result.errors.max_px, image_max);
  }
  if (result.errors.corners > 0) {
    result.errors.rms_px = std::sqrt(sum_sq / (2.0 * result.errors.corners));
    result.errors.mean_px = sum / result.errors.corners;
  }
  return result;
}

std::vector<BoardObservation> noisy_truth_observations(const CameraRig& rig, const BoardWave& wave, double sigma_px,
                                                       std::uint64_t seed) {
  if (!(sigma_px >= 0.0)) throw std::invalid_argument("noisy_truth_observations: sigma_px must be >= 0");
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  const ObjectPoints corners = wave.board.inner_corners().object_points();
  std::vector<BoardObservation> observations;
  for (int v = 0; v < wave.view_count(); ++v)
    for (std::size_t c = 0; c < rig.size(); ++c) {
      if (!wave.seen[static_cast<std::size_t>(v)][c]) continue;
      const int frames = v == wave.registration_view ? wave.registration_frames : 1;
      for (int f = 0; f < frames; ++f) {
        BoardObservation obs{static_cast<int>(c), v, ImagePoints(corners.rows(), 2)};
        for (Eigen::Index k = 0; k < corners.rows(); ++k) {
          const Vec2 pixel =
              rig.project(c, wave.T_world_board[static_cast<std::size_t>(v)] * Vec3(corners.row(k).transpose()));
          obs.corners(k, 0) = pixel.x() + sigma_px * noise(rng);
          obs.corners(k, 1) = pixel.y() + sigma_px * noise(rng);
        }
        observations.push_back(std::move(obs));
      }
    }
  return observations;
}

void split_observations(const std::vector<BoardObservation>& all, const BoardWave& wave,
                        std::vector<BoardObservation>* calibration, std::vector<BoardObservation>* held_out) {
  calibration->clear();
  held_out->clear();
  for (const BoardObservation& obs : all) (obs.view < wave.calibration_view_count ? calibration : held_out)->push_back(obs);
}

}  // namespace tiptrack::vision
