// Image formation of the synthetic renderer (render_frame.hpp has the model).
#include "tiptrack/vision/render_frame.hpp"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>

namespace tiptrack::vision {

namespace {

std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

/// Mid-exposure time of field `field` (0 even rows, 1 odd rows) for a frame at t.
double field_centre(const ExposureOptions& e, double t, int field) {
  if (!e.interlaced) return t;
  return field == 0 ? t - 0.5 * e.field_period_s : t + 0.5 * e.field_period_s;
}

double subframe_time(const ExposureOptions& e, double centre, int k) {
  return centre - 0.5 * e.exposure_s + (k + 0.5) * e.exposure_s / e.subframes;
}

bool ray_hits_sphere(const Vec3& centre, double radius_sq, double x, double y) {
  // Ray d = (x, y, 1) from the optical centre: hit iff the distance of the centre to the line is ≤ r and the
  // sphere is in front: |C × d|² ≤ r²·|d|², C·d > 0.
  const double cd = centre.x() * x + centre.y() * y + centre.z();
  if (cd <= 0.0) return false;
  const double d2 = x * x + y * y + 1.0;
  return centre.squaredNorm() * d2 - cd * cd <= radius_sq * d2;
}

}  // namespace

std::uint64_t render_stream_seed(std::uint64_t seed, std::uint64_t frame_index, int camera_index) {
  return splitmix64(splitmix64(splitmix64(seed) ^ frame_index) ^ static_cast<std::uint64_t>(camera_index + 1));
}

void RenderOptions::validate() const {
  if (!(exposure.exposure_s >= 0.0)) throw std::invalid_argument("exposure_s must be >= 0");
  if (exposure.subframes < 1) throw std::invalid_argument("subframes must be >= 1");
  if (exposure.interlaced && !(exposure.field_period_s > 0.0)) throw std::invalid_argument("field_period_s must be > 0");
  if (!(sensor.defocus_sigma_px >= 0.0)) throw std::invalid_argument("defocus_sigma_px must be >= 0");
  if (!(sensor.read_noise_dn >= 0.0)) throw std::invalid_argument("read_noise_dn must be >= 0");
  if (marker_supersampling < 1 || marker_supersampling > 32) throw std::invalid_argument("marker_supersampling must be in 1..32");
  if (board_supersampling < 1 || board_supersampling > 16) throw std::invalid_argument("board_supersampling must be in 1..16");
  if (roi_noise_margin_px < 0) throw std::invalid_argument("roi_noise_margin_px must be >= 0");
}

FrameRenderer::FrameRenderer(const RenderOptions& options) : options_(options) { options_.validate(); }

const RenderTruth& FrameRenderer::render(const CameraModel& camera, const Eigen::Isometry3d& T_world_cam,
                                         const RenderScene& scene, double t_s, std::uint64_t frame_index,
                                         int camera_index, cv::Mat& image) {
  const int width = camera.intrinsics().width, height = camera.intrinsics().height;
  if (width <= 0 || height <= 0) throw std::invalid_argument("camera image size must be positive");
  if (scene.board) scene.board->validate();
  image.create(height, width, CV_8UC1);
  radiance_.create(height, width, CV_32F);
  const Eigen::Isometry3d T_cam_world = T_world_cam.inverse(Eigen::Isometry);

  truth_.t_s = t_s;
  render_background(camera, T_cam_world, scene);

  // Markers: truth and box of each.
  const std::size_t marker_count = scene.T_world_tool ? scene.tool.markers.size() : 0;
  for (std::size_t m = 0; m < marker_count; ++m)
    if (!(scene.tool.markers[m].radius_m > 0.0) || !scene.tool.markers[m].centre_tool.allFinite())
      throw std::invalid_argument("tool marker '" + scene.tool.markers[m].name + "' needs radius_m > 0 and a finite centre_tool");
  truth_.markers.assign(marker_count, MarkerTruth{});
  if (marker_coverage_.size() < marker_count) marker_coverage_.resize(marker_count);
  for (std::size_t m = 0; m < marker_count; ++m) marker_truth(camera, T_cam_world, scene, t_s, m, &truth_.markers[m]);

  // Regions that need the PSF (and, in ROI mode, noise). A flat background is invariant under the PSF, so
  // without board or occluders only the marker boxes (which include a ≥ 3.5σ flat margin) need filtering.
  const bool full_frame_work = scene.board.has_value() || !scene.occluders.empty();
  const cv::Rect frame(0, 0, width, height);
  const bool roi_noise_only = !options_.noise_outside_rois && !full_frame_work;
  noisy_regions_.clear();
  if (full_frame_work) {
    noisy_regions_.push_back(frame);
  } else {
    const int grow = roi_noise_only ? options_.roi_noise_margin_px : 0;
    for (const MarkerTruth& m : truth_.markers)
      if (!m.roi.empty())
        noisy_regions_.push_back(cv::Rect(m.roi.x - grow, m.roi.y - grow, m.roi.width + 2 * grow, m.roi.height + 2 * grow) & frame);
    // Overlapping boxes are merged so that no pixel is blurred or gets noise twice.
    for (bool merged = true; merged;) {
      merged = false;
      for (std::size_t a = 0; a < noisy_regions_.size() && !merged; ++a)
        for (std::size_t b = a + 1; b < noisy_regions_.size() && !merged; ++b)
          if ((noisy_regions_[a] & noisy_regions_[b]).area() > 0) {
            noisy_regions_[a] |= noisy_regions_[b];
            noisy_regions_.erase(noisy_regions_.begin() + static_cast<std::ptrdiff_t>(b));
            merged = true;
          }
    }
  }

  // Per field (one unless interlaced): marker coverage at the field's exposure times over all rows, composited
  // far to near, occluders, then the PSF, which acts on the optical image of each field before the sensor
  // reads out its rows (blurring the combed frame instead would mix the fields). Field 1 is rendered into a
  // copy of the background and its odd rows are then copied into the frame.
  const int fields = options_.exposure.interlaced ? 2 : 1;
  if (fields == 2) radiance_.copyTo(field_radiance_);
  const double sigma = options_.sensor.defocus_sigma_px;
  for (int field = 0; field < fields; ++field) {
    cv::Mat& layer = field == 0 ? radiance_ : field_radiance_;
    for (std::size_t m = 0; m < marker_count; ++m) marker_coverage(camera, T_cam_world, scene, t_s, m, field);
    composite_markers(scene, field, fields, layer);
    if (!scene.occluders.empty()) apply_occluders(scene, frame, layer);
    if (sigma > 0.0) {
      const int half = std::max(1, static_cast<int>(std::ceil(3.5 * sigma)));
      for (const cv::Rect& region : noisy_regions_) {
        cv::Mat view = layer(region);
        cv::GaussianBlur(view, blur_scratch_, cv::Size(2 * half + 1, 2 * half + 1), sigma, sigma, cv::BORDER_REPLICATE);
        blur_scratch_.copyTo(view);
      }
    }
  }
  if (fields == 2) {
    for (const cv::Rect& region : noisy_regions_)
      for (int v = region.y | 1; v < region.y + region.height; v += 2)
        field_radiance_(cv::Rect(region.x, v, region.width, 1)).copyTo(radiance_(cv::Rect(region.x, v, region.width, 1)));
  }

  // Noise and quantisation: one random stream per (seed, frame, camera); in ROI mode one per region, in order.
  const std::uint64_t stream = render_stream_seed(options_.seed, frame_index, camera_index);
  if (!roi_noise_only) {
    add_noise_and_quantise(frame, stream, image);
  } else {
    const int flat = static_cast<int>(std::lround(std::clamp(scene.background_dn, 0.0, 255.0)));
    image.setTo(cv::Scalar(flat));
    std::uint64_t region_stream = stream;
    for (const cv::Rect& region : noisy_regions_) add_noise_and_quantise(region, splitmix64(region_stream++), image);
  }

  // Board corner truth.
  truth_.board_corners.clear();
  truth_.board_corner_in_image.clear();
  if (scene.board) {
    const ObjectPoints corners = scene.board->inner_corners().object_points();
    for (Eigen::Index k = 0; k < corners.rows(); ++k) {
      const Vec3 p_cam = T_cam_world * (scene.board->T_world_board * Vec3(corners.row(k).transpose()));
      const bool front = p_cam.z() > 1e-3 &&
                         (p_cam.x() * p_cam.x() + p_cam.y() * p_cam.y()) / (p_cam.z() * p_cam.z()) <=
                             camera.monotonic_radius_sq();
      const Vec2 px = front ? camera.project(p_cam) : Vec2::Constant(std::numeric_limits<double>::quiet_NaN());
      truth_.board_corners.push_back(px);
      truth_.board_corner_in_image.push_back(front && camera.in_image(px) ? 1 : 0);
    }
  }
  return truth_;
}

void FrameRenderer::render_background(const CameraModel& camera, const Eigen::Isometry3d& T_cam_world,
                                      const RenderScene& scene) {
  const float background = static_cast<float>(scene.background_dn);
  if (!scene.board) {
    radiance_.setTo(cv::Scalar(background));
    return;
  }
  // Board by inverse mapping. The undistorted rays are computed (Newton, camera_model.cpp) at the pixel corners,
  // once per camera (kept while the intrinsics stay the same), and interpolated bilinearly inside each pixel, as
  // for the markers (error ≈ |∂²n/∂u²|/8 per pixel, about 1e-3 px at the edge of the thesis lenses). Each ray
  // is intersected with the board plane. A pixel whose four
  // corners fall in the same region (one square, the border, or off the board) takes that region's radiance; the
  // others are supersampled S×S. The squares are convex, so this is exact for them; the border frame and the
  // outside are not, and there it misses at most the tip of an outer board corner poking into a pixel between
  // its corners (one square away from any inner corner).
  const CheckerboardTarget& board = *scene.board;
  const Eigen::Isometry3d T_board_cam = (T_cam_world * board.T_world_board).inverse(Eigen::Isometry);
  const Mat3 R = T_board_cam.linear();
  const Vec3 origin = T_board_cam.translation();
  constexpr int kOffBoard = -1, kBorder = -2;
  // Board region (square index, kBorder or kOffBoard) and radiance of a normalised ray.
  const auto region_of = [&](const Vec2& n, double* radiance) {
    *radiance = scene.background_dn;
    if (!std::isfinite(n.x())) return kOffBoard;
    const Vec3 d = R * Vec3(n.x(), n.y(), 1.0);
    if (std::abs(d.z()) <= 1e-12) return kOffBoard;
    const double s = -origin.z() / d.z();
    if (s <= 0.0) return kOffBoard;
    const double x = origin.x() + s * d.x(), y = origin.y() + s * d.y();
    const auto r = board.radiance_at(x, y);
    if (!r) return kOffBoard;
    *radiance = *r;
    const double i = std::floor(x / board.square_m + 1.0), j = std::floor(y / board.square_m + 1.0);
    if (i < 0.0 || j < 0.0 || i >= board.squares_cols || j >= board.squares_rows) return kBorder;
    return static_cast<int>(j) * board.squares_cols + static_cast<int>(i);
  };
  const int width = radiance_.cols, height = radiance_.rows, grid_width = width + 1;
  const std::size_t grid_size = static_cast<std::size_t>(grid_width) * (height + 1);
  const IntrinsicVector intrinsics = camera.intrinsics().as_vector();
  if (board_rays_width_ != width || board_rays_height_ != height || !(board_rays_intrinsics_.array() == intrinsics.array()).all()) {
    board_rays_.resize(grid_size);
    for (int j = 0; j <= height; ++j)
      for (int i = 0; i <= width; ++i) board_rays_[j * grid_width + i] = camera.undistort(Vec2(i - 0.5, j - 0.5));
    board_rays_intrinsics_ = intrinsics;
    board_rays_width_ = width;
    board_rays_height_ = height;
  }
  board_region_.resize(grid_size);
  board_radiance_.resize(grid_size);
  for (std::size_t g = 0; g < grid_size; ++g) {
    double value = 0.0;
    board_region_[g] = region_of(board_rays_[g], &value);
    board_radiance_[g] = static_cast<float>(value);
  }
  const int S = options_.board_supersampling;
  const double inv = 1.0 / (S * S);
  for (int v = 0; v < height; ++v) {
    float* row = radiance_.ptr<float>(v);
    for (int u = 0; u < width; ++u) {
      const std::size_t g00 = static_cast<std::size_t>(v) * grid_width + u, g01 = g00 + grid_width;
      const int region = board_region_[g00];
      const Vec2& n00 = board_rays_[g00];
      const Vec2& n10 = board_rays_[g00 + 1];
      const Vec2& n01 = board_rays_[g01];
      const Vec2& n11 = board_rays_[g01 + 1];
      if (std::isfinite(n00.x()) && std::isfinite(n10.x()) && std::isfinite(n01.x()) && std::isfinite(n11.x()) &&
          board_region_[g00 + 1] == region && board_region_[g01] == region && board_region_[g01 + 1] == region) {
        row[u] = board_radiance_[g00];
        continue;
      }
      double sum = 0.0, value = 0.0;
      for (int b = 0; b < S; ++b) {
        const double fy = (b + 0.5) / S;
        const Vec2 left = n00 + fy * (n01 - n00);
        const Vec2 right = n10 + fy * (n11 - n10);
        for (int a = 0; a < S; ++a) {
          region_of(left + ((a + 0.5) / S) * (right - left), &value);
          sum += value;
        }
      }
      row[u] = static_cast<float>(sum * inv);
    }
  }
}

void FrameRenderer::marker_truth(const CameraModel& camera, const Eigen::Isometry3d& T_cam_world,
                                 const RenderScene& scene, double t_s, std::size_t marker_index, MarkerTruth* truth) {
  const SphereMarker& marker = scene.tool.markers[marker_index];
  const ExposureOptions& e = options_.exposure;
  const CameraIntrinsics& K = camera.intrinsics();
  const double f_max = std::max(std::abs(K.fx), std::abs(K.fy));
  auto centre_at = [&](double t) { return Vec3(T_cam_world * (scene.T_world_tool(t) * marker.centre_tool)); };
  auto projectable = [&](const Vec3& c) {
    return c.z() > marker.radius_m + 0.01 &&
           (c.x() * c.x() + c.y() * c.y()) / (c.z() * c.z()) <= camera.monotonic_radius_sq();
  };

  // Truth at the frame time and at each field's mid-exposure.
  const Vec3 c_mid = centre_at(t_s);
  truth->depth_m = c_mid.z();
  truth->in_front = projectable(c_mid);
  if (truth->in_front) {
    truth->pixel = camera.project(c_mid);
    truth->radius_px = f_max * marker.radius_m / c_mid.z();
    truth->in_image = camera.in_image(truth->pixel);
  }
  for (int field = 0; field < 2; ++field) {
    const Vec3 c = centre_at(field_centre(e, t_s, field));
    truth->field_pixel[field] = projectable(c) ? camera.project(c) : Vec2::Constant(std::numeric_limits<double>::quiet_NaN());
  }

  // Box holding the marker over all sub-frames of both fields, plus blur and distortion margins.
  const int field_count = e.interlaced ? 2 : 1;
  double u_min = 1e300, u_max = -1e300, v_min = 1e300, v_max = -1e300, r_max = 0.0;
  for (int field = 0; field < field_count; ++field) {
    for (int k = 0; k < e.subframes; ++k) {
      const Vec3 c = centre_at(subframe_time(e, field_centre(e, t_s, field), k));
      if (!projectable(c)) continue;
      const Vec2 p = camera.project(c);
      u_min = std::min(u_min, p.x()); u_max = std::max(u_max, p.x());
      v_min = std::min(v_min, p.y()); v_max = std::max(v_max, p.y());
      r_max = std::max(r_max, f_max * marker.radius_m / c.z());
    }
  }
  truth->roi = cv::Rect();
  if (u_min > u_max) return;
  const double margin = 1.5 * r_max + 3.5 * options_.sensor.defocus_sigma_px + 3.0;
  const int x0 = std::max(0, static_cast<int>(std::floor(u_min - margin)));
  const int y0 = std::max(0, static_cast<int>(std::floor(v_min - margin)));
  const int x1 = std::min(K.width, static_cast<int>(std::ceil(u_max + margin)) + 1);
  const int y1 = std::min(K.height, static_cast<int>(std::ceil(v_max + margin)) + 1);
  if (x1 <= x0 || y1 <= y0) return;
  const cv::Rect box(x0, y0, x1 - x0, y1 - y0);
  truth->roi = box;
}

void FrameRenderer::marker_coverage(const CameraModel& camera, const Eigen::Isometry3d& T_cam_world,
                                    const RenderScene& scene, double t_s, std::size_t marker_index, int field) {
  const SphereMarker& marker = scene.tool.markers[marker_index];
  const ExposureOptions& e = options_.exposure;
  const CameraIntrinsics& K = camera.intrinsics();
  const double f_max = std::max(std::abs(K.fx), std::abs(K.fy));
  const cv::Rect& box = truth_.markers[marker_index].roi;
  if (box.empty()) return;
  auto centre_at = [&](double t) { return Vec3(T_cam_world * (scene.T_world_tool(t) * marker.centre_tool)); };
  auto projectable = [&](const Vec3& c) {
    return c.z() > marker.radius_m + 0.01 &&
           (c.x() * c.x() + c.y() * c.y()) / (c.z() * c.z()) <= camera.monotonic_radius_sq();
  };

  // Undistorted rays at the pixel corners of the box, interpolated bilinearly to the S×S samples.
  const int gw = box.width + 1, gh = box.height + 1;
  corner_rays_.resize(static_cast<std::size_t>(gw) * gh);
  for (int j = 0; j < gh; ++j)
    for (int i = 0; i < gw; ++i) corner_rays_[j * gw + i] = camera.undistort(Vec2(box.x - 0.5 + i, box.y - 0.5 + j));

  const int S = options_.marker_supersampling;
  cv::Mat& coverage = marker_coverage_[marker_index];
  coverage.create(box.height, box.width, CV_32F);
  coverage.setTo(cv::Scalar(0));
  const double radius_sq = marker.radius_m * marker.radius_m;
  const double weight = 1.0 / (static_cast<double>(S) * S * e.subframes);
  // Sample grid shifts (below): R2 sequence, centred so that their mean over the K sub-frames is zero (a
  // non-zero mean would displace the blob by it).
  constexpr double kR2x = 0.7548776662466927, kR2y = 0.5698402909980532;
  double mean_x = 0.0, mean_y = 0.0;
  for (int k = 0; k < e.subframes; ++k) {
    mean_x += std::fmod(0.5 + kR2x * k, 1.0) / e.subframes;
    mean_y += std::fmod(0.5 + kR2y * k, 1.0) / e.subframes;
  }
  for (int k = 0; k < e.subframes; ++k) {
      const Vec3 c = centre_at(subframe_time(e, field_centre(e, t_s, field), k));
      if (!projectable(c)) continue;
      // The S×S sample grid is shifted per sub-frame along the R2 low-discrepancy sequence, so that the K
      // sub-frames sample each pixel at K·S² distinct points: a still blob's area (and centroid) is then
      // resolved K times finer than by a fixed grid (≈ 0.03 → 0.005 px centroid error at S = 6, K = 16).
      const double shift_x = (std::fmod(0.5 + kR2x * k, 1.0) - mean_x) / S;
      const double shift_y = (std::fmod(0.5 + kR2y * k, 1.0) - mean_y) / S;
      // Only the pixels near this sub-frame's image.
      const Vec2 p = camera.project(c);
      const double reach = 1.5 * f_max * marker.radius_m / c.z() + 2.0;
      const int i0 = std::max(0, static_cast<int>(std::floor(p.x() - reach)) - box.x);
      const int i1 = std::min(box.width, static_cast<int>(std::ceil(p.x() + reach)) + 1 - box.x);
      const int j0 = std::max(0, static_cast<int>(std::floor(p.y() - reach)) - box.y);
      const int j1 = std::min(box.height, static_cast<int>(std::ceil(p.y() + reach)) + 1 - box.y);
      for (int j = j0; j < j1; ++j) {
        float* row = coverage.ptr<float>(j);
        for (int i = i0; i < i1; ++i) {
          const Vec2& n00 = corner_rays_[j * gw + i];
          const Vec2& n10 = corner_rays_[j * gw + i + 1];
          const Vec2& n01 = corner_rays_[(j + 1) * gw + i];
          const Vec2& n11 = corner_rays_[(j + 1) * gw + i + 1];
          if (!(std::isfinite(n00.x()) && std::isfinite(n10.x()) && std::isfinite(n01.x()) && std::isfinite(n11.x()))) continue;
          int hits = 0;
          for (int b = 0; b < S; ++b) {
            const double fy = (b + 0.5) / S + shift_y;
            const Vec2 left = n00 + fy * (n01 - n00);
            const Vec2 right = n10 + fy * (n11 - n10);
            for (int a = 0; a < S; ++a) {
              const double fx = (a + 0.5) / S + shift_x;
              const Vec2 n = left + fx * (right - left);
              hits += ray_hits_sphere(c, radius_sq, n.x(), n.y()) ? 1 : 0;
            }
          }
          row[i] += static_cast<float>(hits * weight);
        }
      }
  }
}

void FrameRenderer::composite_markers(const RenderScene& scene, int field, int fields, cv::Mat& layer) {
  marker_order_.clear();
  for (std::size_t m = 0; m < truth_.markers.size(); ++m)
    if (!truth_.markers[m].roi.empty()) marker_order_.emplace_back(-truth_.markers[m].depth_m, m);
  std::sort(marker_order_.begin(), marker_order_.end());  // far (most negative −Z) first

  for (std::size_t rank = 0; rank < marker_order_.size(); ++rank) {
    const std::size_t m = marker_order_[rank].second;
    MarkerTruth& truth = truth_.markers[m];
    const cv::Rect& box = truth.roi;
    const cv::Mat& coverage = marker_coverage_[m];
    const float level = static_cast<float>(scene.tool.markers[m].radiance_dn);
    // Visible share: coverage not hidden by the nearer markers (their coverage, as independent area fractions)
    // nor by the occluders (4×4 samples per pixel).
    double flux = 0.0, visible = 0.0;
    for (int j = 0; j < box.height; ++j) {
      const float* cov = coverage.ptr<float>(j);
      float* out = layer.ptr<float>(box.y + j) + box.x;
      for (int i = 0; i < box.width; ++i) {
        if (cov[i] <= 0.0f) continue;
        out[i] = out[i] * (1.0f - cov[i]) + level * cov[i];
        const int u = box.x + i, v = box.y + j;
        double open = 1.0;
        for (std::size_t nearer = rank + 1; nearer < marker_order_.size(); ++nearer) {
          const std::size_t n = marker_order_[nearer].second;
          const cv::Rect& other = truth_.markers[n].roi;
          if (other.contains(cv::Point(u, v))) open *= 1.0 - marker_coverage_[n].at<float>(v - other.y, u - other.x);
        }
        if (!scene.occluders.empty() && open > 0.0) {
          int samples_open = 0;
          for (int b = 0; b < 4; ++b)
            for (int a = 0; a < 4; ++a) {
              const Vec2 q(u - 0.5 + (a + 0.5) / 4, v - 0.5 + (b + 0.5) / 4);
              bool hidden = false;
              for (const ImageOccluder& o : scene.occluders) hidden = hidden || o.contains(q);
              samples_open += hidden ? 0 : 1;
            }
          open *= samples_open / 16.0;
        }
        flux += cov[i];
        visible += cov[i] * open;
      }
    }
    // Interlaced: the mean over the fields.
    if (field == 0) truth.visible_fraction = 0.0;
    truth.visible_fraction += (flux > 0.0 ? visible / flux : 0.0) / fields;
  }
}

void FrameRenderer::apply_occluders(const RenderScene& scene, const cv::Rect& region, cv::Mat& layer) {
  for (const ImageOccluder& o : scene.occluders) {
    if (o.polygon.size() < 3) continue;
    double u0 = 1e300, u1 = -1e300, v0 = 1e300, v1 = -1e300;
    for (const Vec2& p : o.polygon) {
      u0 = std::min(u0, p.x()); u1 = std::max(u1, p.x());
      v0 = std::min(v0, p.y()); v1 = std::max(v1, p.y());
    }
    const cv::Rect bbox = cv::Rect(static_cast<int>(std::floor(u0)), static_cast<int>(std::floor(v0)),
                                   static_cast<int>(std::ceil(u1 - std::floor(u0))) + 2,
                                   static_cast<int>(std::ceil(v1 - std::floor(v0))) + 2) & region;
    const float level = static_cast<float>(o.radiance_dn);
    for (int v = bbox.y; v < bbox.y + bbox.height; ++v) {
      float* row = layer.ptr<float>(v);
      for (int u = bbox.x; u < bbox.x + bbox.width; ++u) {
        int inside = 0;
        for (int b = 0; b < 4; ++b)
          for (int a = 0; a < 4; ++a) inside += o.contains(Vec2(u - 0.5 + (a + 0.5) / 4, v - 0.5 + (b + 0.5) / 4)) ? 1 : 0;
        const float c = inside / 16.0f;
        row[u] = row[u] * (1.0f - c) + level * c;
      }
    }
  }
}

void FrameRenderer::add_noise_and_quantise(const cv::Rect& region, std::uint64_t stream, cv::Mat& image) {
  const SensorOptions& s = options_.sensor;
  std::mt19937_64 rng(stream);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  const float inverse_gain = s.electrons_per_dn > 0.0 ? static_cast<float>(1.0 / s.electrons_per_dn) : 0.0f;
  const float read_var = static_cast<float>(s.read_noise_dn * s.read_noise_dn);
  for (int v = region.y; v < region.y + region.height; ++v) {
    const float* in = radiance_.ptr<float>(v);
    unsigned char* out = image.ptr<unsigned char>(v);
    for (int u = region.x; u < region.x + region.width; ++u) {
      float value = in[u];
      if (s.noise) value += std::sqrt(std::max(0.0f, value) * inverse_gain + read_var) * normal(rng);
      out[u] = static_cast<unsigned char>(std::clamp(std::lround(value), 0l, 255l));
    }
  }
}

}  // namespace tiptrack::vision
