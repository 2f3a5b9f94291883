#pragma once
// Synthetic calibration sessions for a camera rig: checkerboard poses as a person waves the board in front of
// the rig, their rendered 8-bit images through every camera (render_frame.hpp), and the corner observations
// either detected in those images (calib_detect.hpp) or taken from the renderer's truth plus Gaussian noise.
// The rig calibration accuracy check (test_calib_rendered_rig.cpp, tools/bench/bench_rig_calibration.cpp) runs
// the calibration of calib_rig.hpp on these and compares with the truth (calib_rig_accuracy.hpp).
//
// Board poses (all in the truth rig's world frame):
//  - view 0, the registration pose: the board on its holder near the workspace centre, its printed side facing
//    the rig (normal towards the mean camera centre), rows horizontal, placed where every camera sees it whole
//    (registration_board_pose). It defines the calibrated world frame, and its pose in the navigation frame is
//    taken as known (calib_rig.hpp). The board rests on its holder, so registration_frames frames of it are
//    taken, each an observation of the same board pose (calib_rig.hpp averages them): the sensor noise of the
//    registration averages out as 1/√frames. (From one frame, 0.2 px of corner noise leave the whole rig turned
//    by a few mrad about the registration board, ≈ 1–2 mm at the cameras.)
//  - views 1 … calibration_poses: the waved board, as a person calibrating a rig does: a share
//    rig_pose_fraction in front of the whole rig — centre uniform in a cylinder around the wave centre (radius
//    position_radius_m, height ± height_range_m), printed side aimed at the mean camera centre — and the rest in
//    front of one camera at a time, the one that has seen the fewest poses so far — centre on the ray through
//    a pixel drawn uniformly from the central camera_field_fraction of that camera's image, at a distance
//    uniform in [camera_distance_min_m, camera_distance_max_m], printed side aimed at that camera. Each is then tilted by an angle uniform in
//    [0, max_tilt_rad] about a random axis in the board plane and turned about its normal by an angle uniform in
//    ± max_roll_rad. Rig poses tend to be seen by several cameras, camera poses by one or two. A pose is kept
//    when at least one camera sees the whole board.
//  - the held-out poses that follow: drawn the same way, kept when at least two cameras see the whole board;
//    they are not used for calibration, only triangulated against the truth.
// "Sees the whole board": the camera faces the printed side at less than acos(min_facing_cos) from its normal,
// the outer edge of the squares and border (sampled every half square) projects inside the image at least
// margin_px from its edge and inside the monotonic part of the distortion, and the inner corners are at
// least min_corner_spacing_px apart in the image.
#include "tiptrack/vision/calib_bundle.hpp"
#include "tiptrack/vision/camera_rig.hpp"
#include "tiptrack/vision/render_frame.hpp"
#include "tiptrack/vision/render_scene.hpp"

#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace tiptrack::vision {

struct BoardWaveOptions {
  int calibration_poses = 150;  ///< waved poses for the calibration (besides the registration pose)
  int held_out_poses = 10;      ///< waved poses kept out of the calibration
  double rig_pose_fraction = 1.0 / 3.0;
  double position_radius_m = 0.12;
  double height_range_m = 0.10;
  double camera_distance_min_m = 0.6;
  double camera_distance_max_m = 1.0;
  double camera_field_fraction = 0.4;
  double max_tilt_rad = 0.8;
  double max_roll_rad = 0.5;
  double min_facing_cos = 0.5;
  double margin_px = 2.0;
  double min_corner_spacing_px = 6.0;
  int max_attempts = 100000;    ///< candidate poses drawn before giving up
  int registration_frames = 100; ///< frames of the static registration board (3.3 s at 30 Hz)
  std::uint64_t seed = 1;
};

struct BoardWave {
  CheckerboardTarget board;                   ///< the target (its T_world_board is not used)
  std::vector<Eigen::Isometry3d> T_world_board;  ///< per view, truth world frame
  int registration_view = 0;
  int registration_frames = 1;                ///< frames taken of the registration view
  int calibration_view_count = 0;             ///< views [0, count) calibrate, the rest are held out
  /// seen[view][camera]: the camera sees the whole board (criteria above).
  std::vector<std::vector<bool>> seen;

  int view_count() const { return static_cast<int>(T_world_board.size()); }
  /// Number of calibration views seen by exactly k cameras, k = 0..N.
  std::vector<int> calibration_views_by_camera_count(std::size_t camera_count) const;
};

/// The point closest (least squares) to the rays through the image centres ((W−1)/2, (H−1)/2) of all
/// cameras: where a board is best seen by all of them (the optical axes of the thesis rig pass through
/// principal points 10–30 px from the image centres, so their meeting point is not).
Vec3 image_centre_meeting_point(const CameraRig& rig);

/// True if camera `camera` of the rig sees the whole board at T_world_board (criteria in the file comment).
bool camera_sees_whole_board(const CameraRig& rig, std::size_t camera, const CheckerboardTarget& board,
                             const Eigen::Isometry3d& T_world_board, const BoardWaveOptions& options);

/// Smallest distance (px) from the board's outline (squares and border, sampled every half square) to the
/// image edge in camera `camera`; negative if outside, −∞ if a point is behind the camera or beyond the
/// monotonic part of the distortion.
double board_outline_margin_px(const CameraRig& rig, std::size_t camera, const CheckerboardTarget& board,
                               const Eigen::Isometry3d& T_world_board);

/// The registration pose (view 0): the board facing the mean camera centre, rows horizontal, on a holder
/// placed within 0.2 m of `near_world` (grid search, 2 cm steps) where every camera sees the whole board with
/// the largest smallest margin. Throws std::invalid_argument if no such position exists.
Eigen::Isometry3d registration_board_pose(const CameraRig& rig, const CheckerboardTarget& board, const Vec3& near_world,
                                          const BoardWaveOptions& options);

/// Draws the board poses. Throws std::invalid_argument if no registration pose is seen whole by every camera,
/// or if the poses cannot be found within max_attempts.
BoardWave wave_board(const CameraRig& rig, const Vec3& workspace_centre, const CheckerboardTarget& board,
                     const BoardWaveOptions& options = {});

/// One rendered image of the board.
struct RenderedBoardImage {
  int view = 0;
  int camera = 0;
  int frame = 0;                   ///< 0 … registration_frames − 1 for the registration view, else 0
  cv::Mat image;                   ///< 8-bit mono
  std::vector<Vec2> truth_corners; ///< renderer's truth (ChessboardSpec order)
};

/// Renders the board of every view through every camera (all_cameras) or only through the cameras that see it
/// whole; the registration view registration_frames times. Frame index: the view, or view_count() + f − 1 for
/// the registration view's frame f ≥ 1 (independent sensor noise); the renderer's seed is options.seed.
std::vector<RenderedBoardImage> render_board_wave(const CameraRig& rig, const BoardWave& wave,
                                                  const RenderOptions& options, bool all_cameras);

/// Detected corners versus the renderer's truth, over the images where the board was detected.
struct CornerErrorStats {
  int images = 0;             ///< detections compared
  int corners = 0;
  double rms_px = 0.0;        ///< per coordinate: sqrt(Σ(du² + dv²) / (2·corners))
  Vec2 mean_px = Vec2::Zero();///< mean (du, dv)
  double max_px = 0.0;        ///< largest |(du, dv)|
};

struct DetectedBoardObservations {
  std::vector<BoardObservation> observations;  ///< detected boards, corners in detection order
  /// Images where the board was not detected: (view, camera, reason); `seen` tells whether the truth says the
  /// whole board was in view.
  struct Miss {
    int view = 0, camera = 0;
    bool seen = false;
    std::string reason;
  };
  std::vector<Miss> missed;
  int sector_based = 0;      ///< detections that needed the second detector pass (calib_detect.hpp)
  int reordered = 0;         ///< detections whose grid the order rules turned or unmirrored
  int extra = 0;             ///< boards detected in images where the truth says they are not whole in view
  int gross = 0;             ///< detections with a corner more than 2 px from the truth (wrong grid or order)
  CornerErrorStats errors;   ///< against the renderer's truth, over the detections without gross errors
};

/// Detects the board in every rendered image (calib_detect.hpp) and measures the detected corners against the
/// renderer's truth (per image). Every detection is kept as an observation, as a real pipeline would keep it
/// (the truth is only used to measure them), one per frame of the registration view.
DetectedBoardObservations detect_board_wave(const std::vector<RenderedBoardImage>& images, const BoardWave& wave);

/// The renderer's truth corners of every (view, camera) that sees the whole board, plus N(0, sigma_px²) per
/// coordinate (std::mt19937_64 seeded with `seed`); registration_frames observations (independent noise) of
/// the registration view per camera.
std::vector<BoardObservation> noisy_truth_observations(const CameraRig& rig, const BoardWave& wave, double sigma_px,
                                                       std::uint64_t seed);

/// The calibration and the held-out observations of a set (view < / ≥ wave.calibration_view_count).
void split_observations(const std::vector<BoardObservation>& all, const BoardWave& wave,
                        std::vector<BoardObservation>* calibration, std::vector<BoardObservation>* held_out);

}  // namespace tiptrack::vision
