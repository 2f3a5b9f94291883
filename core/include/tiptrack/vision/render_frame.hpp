#pragma once
// Image formation of the synthetic renderer: one 8-bit mono frame of a RenderScene through a CameraModel at
// pose T_world_cam, with ground-truth image points.
//
// Model (per pixel, in DN):
//   L(u) = ∫ PSF(u − u') · (1/E) ∫_exposure radiance(u', t) dt du'            (scene radiance, blurred)
//   I(u) = clamp(round(L(u) + n(u)), 0, 255),  n ~ N(0, L/g + σ_r²)          (shot + read noise)
// - Geometry by inverse mapping: each sample point of the pixel grid is undistorted to a ray (CameraModel::
//   undistort at the pixel corners, bilinearly interpolated to the S×S sub-pixel samples, error ≈ 1e-3 px),
//   and the ray is intersected with the spheres / the board plane. Lens distortion is therefore exact to the
//   model of camera_model.hpp.
// - Anti-aliasing: S×S samples per pixel (box pixel of unit fill factor); a board pixel whose four corners lie
//   in one square (or all in the border, or all off the board) takes that radiance without sampling.
//   On markers the S×S grid is shifted per sub-frame (R2 sequence, zero mean), so that the K sub-frames
//   sample each pixel at K·S² distinct points.
// - Motion blur: K sub-frames at stratified times t_k = t − E/2 + (k + ½)·E/K over the exposure E, averaged.
// - Interlace (thesis Table 1, 2:1 NTSC): rows of even index (field 0) are exposed centred at t − Δ/2 and odd
//   rows (field 1) at t + Δ/2, Δ = field period; each field's exposure is E. Each field's optical image is
//   formed (and blurred by the PSF) on its own, then the sensor reads out its rows.
// - Defocus: Gaussian PSF of σ_psf px applied to the radiance (separable, after geometry and occluders,
//   before noise).
// - Occluders: image polygons in front of everything (before the PSF), supersampled.
// - Noise: Gaussian approximation of Poisson shot noise (g electrons per DN) plus read noise, drawn from
//   std::mt19937_64 seeded by hash(seed, frame_index, camera_index): the same seed, frame and camera give the
//   same image whatever the rendering order.
// - Markers are composited far to near (a nearer sphere hides a farther one), each with its time-averaged
//   coverage c: L ← L·(1 − c) + radiance·c.
// Region of interest: markers are rendered only inside the box that holds their image over the exposure (plus
// blur margins). The background (flat, or the board) is rendered full frame; with noise_outside_rois = false
// (and no board or occluder) only the marker boxes grown by roi_noise_margin_px get noise, which is faster and
// still gives a tracking window centred on the marker a noisy border; the rest of the frame reads the
// noiseless rounded background.
//
// Truth: the projection of each marker's 3-D centre at the frame time t (mid-exposure; for an interlaced frame
// also each field's mid-exposure) and the projections of the board's inner corners. The image of a sphere is
// an ellipse whose centre differs from the projected centre by ≈ f·tanθ·(r/Z)² (< 0.005 px for the default
// pen on the thesis rig); the detectors estimate the intensity centroid of the blob, which for a blob moving
// at constant image velocity is the image at mid-exposure (docs/detection.md).
#include "tiptrack/vision/camera_model.hpp"
#include "tiptrack/vision/render_scene.hpp"

#include <opencv2/core.hpp>

#include <cstdint>
#include <limits>
#include <vector>

namespace tiptrack::vision {

struct ExposureOptions {
  double exposure_s = 1.0 / 60.0;
  int subframes = 16;               ///< K ≥ 1; 1 = no motion blur
  bool interlaced = false;
  double field_period_s = 1.0 / 59.94;  ///< NTSC
};

struct SensorOptions {
  double defocus_sigma_px = 0.7;    ///< Gaussian PSF σ; 0 = in focus
  double electrons_per_dn = 50.0;   ///< g; ≤ 0 disables shot noise
  double read_noise_dn = 1.0;       ///< σ_r (thesis Table 1: S/N 48 dB of 255 ≈ 1 DN)
  bool noise = true;
};

struct RenderOptions {
  ExposureOptions exposure;
  SensorOptions sensor;
  int marker_supersampling = 6;  ///< S per axis on marker regions
  int board_supersampling = 3;   ///< S per axis for the board (full frame)
  std::uint64_t seed = 1;
  bool noise_outside_rois = true;
  int roi_noise_margin_px = 12;  ///< growth of the marker boxes that get noise when noise_outside_rois = false

  /// Throws std::invalid_argument naming the bad field.
  void validate() const;
};

struct MarkerTruth {
  Vec2 pixel = Vec2::Constant(std::numeric_limits<double>::quiet_NaN());  ///< projection of the centre at t
  Vec2 field_pixel[2] = {pixel, pixel};  ///< at each field's mid-exposure (interlaced; else = pixel)
  double depth_m = 0;                ///< Z of the centre in the camera frame at t
  double radius_px = 0;              ///< ≈ f·r/Z
  bool in_front = false;             ///< Z > r + 1 cm at t
  bool in_image = false;             ///< projected centre inside the image
  double visible_fraction = 0;       ///< share of the marker's rendered flux not hidden by occluders or nearer
                                     ///< markers (0 when out of view)
  cv::Rect roi;                      ///< pixel box the marker was rendered into (empty if none)
};

struct RenderTruth {
  double t_s = 0;
  std::vector<MarkerTruth> markers;           ///< same order as ToolModel::markers
  std::vector<Vec2> board_corners;            ///< inner corners (ChessboardSpec order); NaN if behind
  std::vector<unsigned char> board_corner_in_image;
};

/// Renders frames; holds reusable work buffers (no heap allocation per frame once sizes are stable).
class FrameRenderer {
 public:
  explicit FrameRenderer(const RenderOptions& options = {});
  const RenderOptions& options() const { return options_; }

  /// Renders the scene at frame time t into `image` (reallocated only if its size/type differ) and returns
  /// the truth (a reference to an internal buffer, valid until the next call).
  const RenderTruth& render(const CameraModel& camera, const Eigen::Isometry3d& T_world_cam, const RenderScene& scene,
                            double t_s, std::uint64_t frame_index, int camera_index, cv::Mat& image);

 private:
  void render_background(const CameraModel& camera, const Eigen::Isometry3d& T_cam_world, const RenderScene& scene);
  /// Truth of one marker and the box it is rendered into.
  void marker_truth(const CameraModel& camera, const Eigen::Isometry3d& T_cam_world, const RenderScene& scene,
                    double t_s, std::size_t marker_index, MarkerTruth* truth);
  /// Its coverage in its box, time-averaged over the exposure of `field` (marker_coverage_[marker_index]).
  void marker_coverage(const CameraModel& camera, const Eigen::Isometry3d& T_cam_world, const RenderScene& scene,
                       double t_s, std::size_t marker_index, int field);
  /// Composites the markers far to near into `layer` and adds this field's share of visible_fraction.
  void composite_markers(const RenderScene& scene, int field, int fields, cv::Mat& layer);
  void apply_occluders(const RenderScene& scene, const cv::Rect& region, cv::Mat& layer);
  void add_noise_and_quantise(const cv::Rect& region, std::uint64_t stream, cv::Mat& image);

  RenderOptions options_;
  cv::Mat radiance_;          ///< CV_32F, full frame (field 0 when interlaced)
  cv::Mat field_radiance_;    ///< CV_32F, full frame: field 1 when interlaced
  std::vector<cv::Mat> marker_coverage_;  ///< CV_32F per marker, its truth roi
  std::vector<std::pair<double, std::size_t>> marker_order_;  ///< (−depth, index): far to near
  cv::Mat blur_scratch_;
  std::vector<Vec2> corner_rays_;
  // Board background: undistorted rays at the pixel corners, kept while the camera stays the same (they depend
  // on the intrinsics only), and each corner's board region and radiance for the current pose.
  std::vector<Vec2> board_rays_;
  IntrinsicVector board_rays_intrinsics_ = IntrinsicVector::Constant(std::numeric_limits<double>::quiet_NaN());
  int board_rays_width_ = 0, board_rays_height_ = 0;
  std::vector<int> board_region_;
  std::vector<float> board_radiance_;
  std::vector<cv::Rect> noisy_regions_;
  RenderTruth truth_;
  bool background_is_board_ = false;
};

/// Stream seed for (seed, frame, camera): splitmix64 of the combination.
std::uint64_t render_stream_seed(std::uint64_t seed, std::uint64_t frame_index, int camera_index);

}  // namespace tiptrack::vision
