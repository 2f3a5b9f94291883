// Joint calibration of the thesis rig from rendered checkerboards.
//
// A person waves the 8×9-square, 50 mm board (thesis §3.3.2) in front of the four thesis cameras
// (calib_synthetic_rig.hpp); the rig is calibrated (Zhang per camera, world = the registration board pose seen by
// all cameras, joint bundle adjustment; calib_rig.hpp) and compared with the truth in the navigation frame
// (calib_rig_accuracy.hpp). Two corner sources:
//   (a) detected: the corners found by calib_detect in the rendered 8-bit images;
//   (b) noisy truth: the renderer's exact corners plus N(0, σ²) per coordinate (σ = 0.2 px, the spec).
//
// Usage: bench_rig_calibration [--source detected|noisy|both] [--seed N] [--poses N] [--held-out N]
//                              [--sigma PX] [--free-k3] [--registration-frames N] [--each-frame] [--trials N]
//                              [--max-tilt RAD] [--min-facing-cos C] [--field-fraction F] [--rig-fraction F]
//                              [--write-images DIR]
// --write-images DIR writes every rendered image as DIR/<camera>_<NN>.png (calibration poses) and
// DIR/held_out/<camera>_<NN>.png, and the truth as DIR/truth.yaml (OpenCV FileStorage), for
// `tiptrack calibrate-cameras --images DIR --board 8x7 --square 50mm --stereo` (docs/calibration.md).
#include "tiptrack/vision/calib_rig.hpp"
#include "tiptrack/vision/calib_rig_accuracy.hpp"
#include "tiptrack/vision/calib_synthetic_rig.hpp"
#include "tiptrack/vision/thesis_rig.hpp"

#include <opencv2/core/persistence.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

namespace tv = tiptrack::vision;
using tiptrack::CameraRig;
using tiptrack::Vec3;

namespace {

struct Arguments {
  std::string source = "both";
  std::uint64_t seed = 1;
  int poses = 150;
  int held_out = 10;
  double sigma_px = 0.2;
  bool free_k3 = false;
  bool each_frame = false;  // weight every registration frame in the bundle instead of their mean
  int registration_frames = 100;
  int trials = 1;  // (b) only: Monte-Carlo over noise seeds, same board poses
  tv::BoardWaveOptions wave;  // --max-tilt, --min-facing-cos, --field-fraction, --rig-fraction
  std::string write_images;
};

Arguments parse(int argc, char** argv) {
  Arguments a;
  for (int i = 1; i < argc; ++i) {
    const std::string key = argv[i];
    const auto value = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "%s needs a value\n", key.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (key == "--source") a.source = value();
    else if (key == "--seed") a.seed = std::stoull(value());
    else if (key == "--poses") a.poses = std::stoi(value());
    else if (key == "--held-out") a.held_out = std::stoi(value());
    else if (key == "--sigma") a.sigma_px = std::stod(value());
    else if (key == "--free-k3") a.free_k3 = true;
    else if (key == "--each-frame") a.each_frame = true;
    else if (key == "--registration-frames") a.registration_frames = std::stoi(value());
    else if (key == "--trials") a.trials = std::stoi(value());
    else if (key == "--max-tilt") a.wave.max_tilt_rad = std::stod(value());
    else if (key == "--min-facing-cos") a.wave.min_facing_cos = std::stod(value());
    else if (key == "--field-fraction") a.wave.camera_field_fraction = std::stod(value());
    else if (key == "--rig-fraction") a.wave.rig_pose_fraction = std::stod(value());
    else if (key == "--write-images") a.write_images = value();
    else {
      std::fprintf(stderr, "unknown argument %s (see the file comment for usage)\n", key.c_str());
      std::exit(2);
    }
  }
  if (a.source != "detected" && a.source != "noisy" && a.source != "both") {
    std::fprintf(stderr, "--source must be detected, noisy or both\n");
    std::exit(2);
  }
  return a;
}

double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

cv::Mat to_cv(const Eigen::Matrix4d& m) {
  cv::Mat out(4, 4, CV_64F);
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) out.at<double>(r, c) = m(r, c);
  return out;
}

std::string view_id(int view) {
  char text[16];
  std::snprintf(text, sizeof text, "%02d", view);
  return text;
}

void write_images(const std::string& directory, const CameraRig& truth, const tv::BoardWave& wave,
                  const std::vector<tv::RenderedBoardImage>& images) {
  namespace fs = std::filesystem;
  fs::create_directories(fs::path(directory) / "held_out");
  for (const tv::RenderedBoardImage& image : images) {
    if (image.frame > 0) continue;  // one image per camera and board pose (the CLI's naming rule)
    const bool held_out = image.view >= wave.calibration_view_count;
    const fs::path path = (held_out ? fs::path(directory) / "held_out" : fs::path(directory)) /
                          (truth.camera(static_cast<std::size_t>(image.camera)).name + "_" + view_id(image.view) + ".png");
    cv::imwrite(path.string(), image.image);
  }
  // The truth in the layout of rig/tiptrack/vision_calibration/opencv_yaml.py (load_rig_yaml reads it), plus the board
  // poses of the views.
  cv::FileStorage out((fs::path(directory) / "truth.yaml").string(), cv::FileStorage::WRITE);
  out << "format" << "tiptrack-cameras";
  out << "version" << 1;
  out << "units" << "K in px; D = OpenCV (k1, k2, p1, p2, k3), dimensionless; T_* 4x4 homogeneous, translation in m";
  out << "world_frame" << "truth: world frame of the thesis rig preset (core/include/tiptrack/vision/thesis_rig.hpp)";
  out << "T_nav_world" << to_cv(truth.T_nav_world().matrix());
  out << "cameras" << "[";
  for (const auto& camera : truth.cameras()) {
    const auto& k = camera.model.intrinsics();
    cv::Mat K = (cv::Mat_<double>(3, 3) << k.fx, k.skew, k.cx, 0, k.fy, k.cy, 0, 0, 1);
    cv::Mat D = (cv::Mat_<double>(1, 5) << k.k1, k.k2, k.p1, k.p2, k.k3);
    out << "{" << "name" << camera.name << "image_width" << k.width << "image_height" << k.height << "K" << K << "D" << D
        << "T_world_cam" << to_cv(camera.T_world_cam.matrix()) << "}";
  }
  out << "]";
  out << "board" << "{" << "inner_cols" << wave.board.inner_corners().inner_cols << "inner_rows"
      << wave.board.inner_corners().inner_rows << "square_m" << wave.board.square_m << "}";
  out << "registration_view" << view_id(wave.registration_view);
  out << "views" << "[";
  for (int v = 0; v < wave.view_count(); ++v)
    out << "{" << "id" << view_id(v) << "held_out" << (v >= wave.calibration_view_count ? 1 : 0) << "T_world_board"
        << to_cv(wave.T_world_board[static_cast<std::size_t>(v)].matrix()) << "}";
  out << "]";
}

void print_accuracy(const char* label, const tv::RigCalibration& calibration, const tv::RigAccuracy& accuracy,
                    double corner_sigma_px) {
  const tv::BundleResult& b = calibration.bundle;
  std::printf("\n== %s ==\n", label);
  std::printf("bundle: %s\n", b.report.c_str());
  std::printf("bundle rms %.4f px (per coordinate %.4f), sqrt(variance factor) %.4f px, world = view %d\n", b.rms_px,
              b.rms_px / std::sqrt(2.0), std::sqrt(b.variance_factor), calibration.reference_view);
  std::printf("%-5s %6s | %9s %9s %7s | %9s %9s %7s | %11s %11s | %8s  %-23s %-23s | %8s\n", "cam", "views",
              "fx err %", "fx err px", "σ px", "fy err %", "fy err px", "σ px", "cx err (σ)", "cy err (σ)", "centre",
              "centre err xyz (world) mm", "σ xyz (bundle) mm", "rot mrad");
  for (std::size_t c = 0; c < accuracy.cameras.size(); ++c) {
    const tv::CameraAccuracy& a = accuracy.cameras[c];
    const Vec3 error_mm = 1e3 * a.centre_error_world_m, sigma_mm = 1e3 * a.centre_sigma_world_m;
    std::printf("%-5s %6zu | %+9.4f %+9.4f %7.4f | %+9.4f %+9.4f %7.4f | %+5.2f(%4.2f) %+5.2f(%4.2f) | %6.3fmm  "
                "%+6.3f %+6.3f %+6.3f    %6.3f %6.3f %6.3f  | %8.4f\n",
                a.name.c_str(), calibration.view_of[c].size(), 100 * a.fx_error_rel, a.fx_error_px, a.fx_sigma_px,
                100 * a.fy_error_rel, a.fy_error_px, a.fy_sigma_px, a.cx_error_px, a.cx_sigma_px, a.cy_error_px,
                a.cy_sigma_px, 1e3 * a.centre_error_m(), error_mm.x(), error_mm.y(), error_mm.z(), sigma_mm.x(),
                sigma_mm.y(), sigma_mm.z(), 1e3 * a.rotation_error_rad);
  }
  std::printf("worst focal error %.4f %% (limit 0.3 %%), worst camera-centre error %.3f mm (limit 2 mm)\n",
              100 * accuracy.worst_focal_rel, 1e3 * accuracy.worst_centre_m);
  const auto row = [](const char* name, const tv::TriangulatedCornerErrors& e) {
    std::printf("  %-34s %5d points  RMS %.3f mm  (x %.3f y %.3f z %.3f)  max %.3f mm  predicted %.3f mm\n", name,
                e.points, 1e3 * e.rms_m, 1e3 * e.rms_axis_m.x(), 1e3 * e.rms_axis_m.y(), 1e3 * e.rms_axis_m.z(),
                1e3 * e.max_m, 1e3 * e.predicted_rms_m);
  };
  std::printf("held-out board corners, N-view triangulation, navigation frame (σ = %.3f px for the prediction):\n",
              corner_sigma_px);
  row("measured (observed, calibrated rig)", accuracy.held_out);
  row("calibration alone (exact, calib.)", accuracy.held_out_calibration);
  row("noise floor (observed, true rig)", accuracy.held_out_noise_floor);
  for (std::size_t k = 2; k < accuracy.held_out_by_camera_count.size(); ++k) {
    if (accuracy.held_out_by_camera_count[k].points == 0) continue;
    char name[64];
    std::snprintf(name, sizeof name, "measured, corners seen by %zu cameras", k);
    row(name, accuracy.held_out_by_camera_count[k]);
  }
}

tv::WaveCalibration calibrate(const CameraRig& truth, const tv::BoardWave& wave,
                              const std::vector<tv::BoardObservation>& observations, const Arguments& args,
                              double sigma_px) {
  tv::RigCalibrationOptions options;
  options.single.fix_k3 = !args.free_k3;
  options.bundle.fix_k3 = !args.free_k3;
  options.average_repeated_frames = !args.each_frame;
  return tv::calibrate_and_assess(truth, wave, observations, options, sigma_px);
}

}  // namespace

int main(int argc, char** argv) {
  const Arguments args = parse(argc, argv);
  const CameraRig truth = tiptrack::thesis_rig();
  const Vec3 centre = tv::image_centre_meeting_point(truth);
  tv::BoardWaveOptions wave_options = args.wave;
  wave_options.calibration_poses = args.poses;
  wave_options.held_out_poses = args.held_out;
  wave_options.seed = args.seed;
  wave_options.registration_frames = args.registration_frames;
  const tv::CheckerboardTarget board;  // 8×9 squares of 50 mm (thesis §3.3.2), 25 mm border
  auto start = std::chrono::steady_clock::now();
  const tv::BoardWave wave = tv::wave_board(truth, centre, board, wave_options);
  std::printf("thesis rig, board %dx%d inner corners of %.0f mm, seed %llu: %d calibration views (view 0 = registration), "
              "%d held out, %d frames of the registration view (%.2f s)\n",
              board.inner_corners().inner_cols, board.inner_corners().inner_rows, 1e3 * board.square_m,
              static_cast<unsigned long long>(args.seed), wave.calibration_view_count,
              wave.view_count() - wave.calibration_view_count, wave.registration_frames, seconds_since(start));
  const std::vector<int> histogram = wave.calibration_views_by_camera_count(truth.size());
  std::printf("wave centre (meeting point of the image-centre rays, world) %.3f %.3f %.3f m\n", centre.x(), centre.y(), centre.z());
  std::printf("calibration views seen whole by k cameras:");
  for (std::size_t k = 1; k < histogram.size(); ++k) std::printf("  k=%zu: %d", k, histogram[k]);
  std::printf("\nviews per camera (truth):");
  for (std::size_t c = 0; c < truth.size(); ++c) {
    int n = 0;
    for (int v = 0; v < wave.calibration_view_count; ++v) n += wave.seen[static_cast<std::size_t>(v)][c] ? 1 : 0;
    std::printf("  %s %d", truth.camera(c).name.c_str(), n);
  }
  std::printf("\n");

  if ((args.source == "noisy" || args.source == "both") && args.trials > 1) {
    // Monte-Carlo over the corner noise: how the limits hold, and whether the bundle's σ match the errors.
    start = std::chrono::steady_clock::now();
    std::vector<double> worst_focal, worst_centre, calibration_rms, measured_rms;
    double normalised_focal_sq = 0.0, normalised_centre_sq = 0.0;
    int focal_n = 0, centre_n = 0;
    for (int t = 0; t < args.trials; ++t) {
      const std::vector<tv::BoardObservation> all =
          tv::noisy_truth_observations(truth, wave, args.sigma_px, args.seed + 1000 + static_cast<std::uint64_t>(t));
      const tv::RigAccuracy accuracy = calibrate(truth, wave, all, args, args.sigma_px).accuracy;
      worst_focal.push_back(accuracy.worst_focal_rel);
      worst_centre.push_back(accuracy.worst_centre_m);
      calibration_rms.push_back(accuracy.held_out_calibration.rms_m);
      measured_rms.push_back(accuracy.held_out.rms_m);
      for (const tv::CameraAccuracy& a : accuracy.cameras) {
        normalised_focal_sq += std::pow(a.fx_error_px / a.fx_sigma_px, 2) + std::pow(a.fy_error_px / a.fy_sigma_px, 2);
        focal_n += 2;
        normalised_centre_sq += a.centre_error_world_m.cwiseQuotient(a.centre_sigma_world_m).squaredNorm();
        centre_n += 3;
      }
    }
    const auto summary = [&](const char* name, std::vector<double> values, double scale, const char* unit, double limit) {
      std::sort(values.begin(), values.end());
      const int pass = static_cast<int>(std::count_if(values.begin(), values.end(), [&](double v) { return v < limit; }));
      std::printf("  %-36s median %.4f %s, 90th percentile %.4f %s, max %.4f %s; below %.3g %s in %d of %zu\n", name,
                  scale * values[values.size() / 2], unit, scale * values[(values.size() * 9) / 10], unit,
                  scale * values.back(), unit, scale * limit, unit, pass, values.size());
    };
    std::printf("\n== (b) Monte-Carlo, %d noise seeds, same board poses [%.1f s] ==\n", args.trials, seconds_since(start));
    summary("worst focal error", worst_focal, 100.0, "%", 0.003);
    summary("worst camera-centre error", worst_centre, 1e3, "mm", 0.002);
    summary("held-out RMS, calibration alone", calibration_rms, 1e3, "mm", 0.0005);
    summary("held-out RMS, measured", measured_rms, 1e3, "mm", 0.0005);
    std::printf("  bundle σ vs actual error: RMS of error/σ = %.2f for fx, fy and %.2f for the centre axes (1 = σ "
                "right)\n", std::sqrt(normalised_focal_sq / focal_n), std::sqrt(normalised_centre_sq / centre_n));
  }

  if (args.source == "noisy" || args.source == "both") {
    start = std::chrono::steady_clock::now();
    const std::vector<tv::BoardObservation> all = tv::noisy_truth_observations(truth, wave, args.sigma_px, args.seed + 1000);
    const tv::WaveCalibration result = calibrate(truth, wave, all, args, args.sigma_px);
    char label[128];
    std::snprintf(label, sizeof label, "(b) renderer truth + N(0, %.2f px) per coordinate  [%.2f s]", args.sigma_px,
                  seconds_since(start));
    print_accuracy(label, result.calibration, result.accuracy, args.sigma_px);
  }

  if (args.source == "detected" || args.source == "both") {
    start = std::chrono::steady_clock::now();
    const bool all_cameras = !args.write_images.empty();
    tv::RenderOptions render_options;
    render_options.seed = args.seed;
    const std::vector<tv::RenderedBoardImage> images = tv::render_board_wave(truth, wave, render_options, all_cameras);
    const double render_s = seconds_since(start);
    if (!args.write_images.empty()) write_images(args.write_images, truth, wave, images);
    start = std::chrono::steady_clock::now();
    const tv::DetectedBoardObservations detected = tv::detect_board_wave(images, wave);
    const double detect_s = seconds_since(start);
    int missed_seen = 0;
    for (const auto& miss : detected.missed) missed_seen += miss.seen ? 1 : 0;
    std::printf("\nrendered %zu images (%s) in %.2f s (%.1f ms each); detection %.2f s (%.1f ms each)\n", images.size(),
                all_cameras ? "every camera" : "cameras that see the whole board", render_s,
                1e3 * render_s / images.size(), detect_s, 1e3 * detect_s / images.size());
    std::printf("detected %zu boards (%d by the sector-based second pass, %d reordered, %d where the truth says not "
                "whole in view, %d with gross errors); missed %d of the boards in view\n",
                detected.observations.size(), detected.sector_based, detected.reordered, detected.extra, detected.gross,
                missed_seen);
    std::printf("detected-corner error vs renderer truth: %d images, %d corners, RMS %.4f px per coordinate, mean "
                "(%+.4f, %+.4f) px, max %.3f px\n",
                detected.errors.images, detected.errors.corners, detected.errors.rms_px, detected.errors.mean_px.x(),
                detected.errors.mean_px.y(), detected.errors.max_px);
    start = std::chrono::steady_clock::now();
    const tv::WaveCalibration result = calibrate(truth, wave, detected.observations, args, detected.errors.rms_px);
    char label[128];
    std::snprintf(label, sizeof label, "(a) corners detected in the rendered images  [calibration %.2f s]",
                  seconds_since(start));
    print_accuracy(label, result.calibration, result.accuracy, detected.errors.rms_px);
  }
  return 0;
}
