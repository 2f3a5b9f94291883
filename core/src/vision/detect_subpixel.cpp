// Sub-pixel marker detector: background-subtracted intensity-weighted centroid (detect_subpixel.hpp).
#include "tiptrack/vision/detect_subpixel.hpp"

#include <Eigen/Eigenvalues>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace tiptrack::vision {

namespace {

/// 1.4826·MAD is σ for Gaussian data; a floor of 1/√12 DN (quantisation) keeps flat synthetic borders sane.
constexpr double kMadToSigma = 1.4826;
constexpr double kQuantisationSigma = 0.2887;

double median_of(std::vector<float>& v) {
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

}  // namespace

void SubpixelDetectorOptions::validate() const {
  if (!(min_snr > 0)) throw std::invalid_argument("subpixel min_snr must be > 0");
  if (!(core_snr > 0)) throw std::invalid_argument("subpixel core_snr must be > 0");
  if (!(aperture_sigmas > 0)) throw std::invalid_argument("subpixel aperture_sigmas must be > 0");
  if (!(max_aperture_px >= 2)) throw std::invalid_argument("subpixel max_aperture_px must be >= 2");
  if (iterations < 1) throw std::invalid_argument("subpixel iterations must be >= 1");
  if (!(electrons_per_dn >= 0)) throw std::invalid_argument("subpixel electrons_per_dn must be >= 0");
  if (!(blend_margin_px >= 0)) throw std::invalid_argument("subpixel blend_margin_px must be >= 0");
  if (!(inner_aperture_fraction > 0 && inner_aperture_fraction <= 1)) throw std::invalid_argument("subpixel inner_aperture_fraction must be in (0, 1]");
  if (!(asymmetry_limit_px > 0)) throw std::invalid_argument("subpixel asymmetry_limit_px must be > 0");
  if (!(asymmetry_snr > 0)) throw std::invalid_argument("subpixel asymmetry_snr must be > 0");
  if (!(clutter_snr > 0)) throw std::invalid_argument("subpixel clutter_snr must be > 0");
  if (!(max_side_step_dn >= 0)) throw std::invalid_argument("subpixel max_side_step_dn must be >= 0");
  if (max_clutter_pixels < 0) throw std::invalid_argument("subpixel max_clutter_pixels must be >= 0");
  if (!(saddle_snr > 0)) throw std::invalid_argument("subpixel saddle_snr must be > 0");
  if (!(saddle_fraction > 0 && saddle_fraction < 1)) throw std::invalid_argument("subpixel saddle_fraction must be in (0, 1)");
}

SubpixelDetector::SubpixelDetector(const SubpixelDetectorOptions& options) : options_(options) { options_.validate(); }

MarkerDetection SubpixelDetector::detect(const cv::Mat& image, const cv::Rect& requested) {
  if (image.type() != CV_8UC1) throw std::invalid_argument("detector needs an 8-bit single-channel image");
  MarkerDetection r;
  const cv::Rect window = requested & cv::Rect(0, 0, image.cols, image.rows);
  r.window = window;
  r.status = DetectionStatus::kLowContrast;
  if (window.width < 5 || window.height < 5) return r;
  const int w = window.width, h = window.height;

  // 1. Background and noise from the border ring, collected side by side (top, bottom, left, right).
  border_.clear();
  for (int i = 0; i < w; ++i) border_.push_back(image.at<unsigned char>(window.y, window.x + i));
  for (int i = 0; i < w; ++i) border_.push_back(image.at<unsigned char>(window.y + h - 1, window.x + i));
  for (int j = 1; j < h - 1; ++j) border_.push_back(image.at<unsigned char>(window.y + j, window.x));
  for (int j = 1; j < h - 1; ++j) border_.push_back(image.at<unsigned char>(window.y + j, window.x + w - 1));
  // Flatness: the four sides' medians must agree (an occluder's or the board's edge across the window
  // shifts one or two of them by its contrast; noise moves a median of n pixels by 1.25σ/√n).
  const std::size_t side_start[5] = {0, static_cast<std::size_t>(w), static_cast<std::size_t>(2 * w),
                                     static_cast<std::size_t>(2 * w + h - 2), border_.size()};
  values_.assign(border_.begin(), border_.end());
  double side_low = 1e300, side_high = -1e300;
  for (int side = 0; side < 4; ++side) {
    const auto first = values_.begin() + static_cast<std::ptrdiff_t>(side_start[side]);
    const auto last = values_.begin() + static_cast<std::ptrdiff_t>(side_start[side + 1]);
    const auto mid = first + (last - first) / 2;
    std::nth_element(first, mid, last);
    side_low = std::min(side_low, static_cast<double>(*mid));
    side_high = std::max(side_high, static_cast<double>(*mid));
  }
  // The median of 8-bit values is an integer; the mean of the ring values within 3σ of it (σ from the MAD) is
  // an unbiased continuous estimate, and their standard deviation the noise.
  const double median = median_of(values_);
  for (std::size_t k = 0; k < border_.size(); ++k) values_[k] = std::abs(border_[k] - static_cast<float>(median));
  const double mad_sigma = std::max(kMadToSigma * median_of(values_), 0.5);
  double ring_sum = 0, ring_sum_sq = 0;
  int ring_count = 0;
  for (const float value : border_) {
    const double d = value - median;
    if (std::abs(d) > 3.0 * mad_sigma) continue;
    ring_sum += d;
    ring_sum_sq += d * d;
    ++ring_count;
  }
  const double ring_mean = ring_sum / ring_count;  // the median itself always qualifies: count ≥ 1
  const double background = median + ring_mean;
  const double sigma = std::max(std::sqrt(std::max(ring_sum_sq / ring_count - ring_mean * ring_mean, 0.0)), kQuantisationSigma);
  r.background_dn = background;
  r.noise_dn = sigma;
  const double side_tolerance = std::max(options_.max_side_step_dn, 4.0 * 1.2533 * sigma / std::sqrt(std::min(w, h) - 2.0));
  if (side_high - side_low > side_tolerance) {
    r.status = DetectionStatus::kClutter;  // the border is not flat background: an edge crosses the window
    return r;
  }

  // 2. Peak: of the local maxima of the 3×3 mean that clear the threshold, the one nearest the window centre
  //    (a tracking window is centred on the prediction; another marker may share the window).
  values_.resize(static_cast<std::size_t>(w) * h);
  for (int j = 0; j < h; ++j) {
    const unsigned char* row = image.ptr<unsigned char>(window.y + j) + window.x;
    for (int i = 0; i < w; ++i) values_[j * w + i] = static_cast<float>(row[i] - background);
  }
  means_.assign(values_.size(), -std::numeric_limits<float>::infinity());
  float highest = -std::numeric_limits<float>::infinity();
  for (int j = 1; j < h - 1; ++j) {
    for (int i = 1; i < w - 1; ++i) {
      float s = 0;
      for (int b = -1; b <= 1; ++b)
        for (int a = -1; a <= 1; ++a) s += values_[(j + b) * w + i + a];
      means_[j * w + i] = s / 9.0f;
      highest = std::max(highest, s / 9.0f);
    }
  }
  r.peak_dn = highest;
  const float threshold = static_cast<float>(std::max(options_.min_snr * sigma / 3.0, options_.min_contrast_dn));
  const double ci = 0.5 * (w - 1), cj = 0.5 * (h - 1);
  double nearest = std::numeric_limits<double>::infinity();
  int peak_i = -1, peak_j = -1;
  peaks_.clear();
  for (int j = 1; j < h - 1; ++j) {
    for (int i = 1; i < w - 1; ++i) {
      const float m = means_[j * w + i];
      if (m < threshold) continue;
      bool local_max = true;
      for (int b = -1; b <= 1 && local_max; ++b)
        for (int a = -1; a <= 1; ++a) local_max = local_max && means_[(j + b) * w + i + a] <= m;
      if (!local_max) continue;
      peaks_.push_back(j * w + i);
      const double d = (i - ci) * (i - ci) + (j - cj) * (j - cj);
      if (d < nearest) { nearest = d; peak_i = i; peak_j = j; }
    }
  }
  if (peak_i < 0) return r;
  r.peak_dn = means_[peak_j * w + peak_i];

  // 3. Core: 8-connected pixels above core_snr·σ around the brightest pixel of the peak's 3×3.
  int seed = peak_j * w + peak_i;
  for (int b = -1; b <= 1; ++b)
    for (int a = -1; a <= 1; ++a) {
      const int k = (peak_j + b) * w + peak_i + a;
      if (values_[k] > values_[seed]) seed = k;
    }
  const float core_level = static_cast<float>(options_.core_snr * sigma);
  core_.assign(values_.size(), 0);
  stack_.clear();
  stack_.push_back(seed);
  core_[seed] = 1;
  double f0 = 0, sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
  while (!stack_.empty()) {
    const int k = stack_.back();
    stack_.pop_back();
    const int i = k % w, j = k / w;
    const double wk = std::max(values_[k], 0.0f);
    f0 += wk; sx += wk * i; sy += wk * j; sxx += wk * i * i; syy += wk * j * j; sxy += wk * i * j;
    for (int b = -1; b <= 1; ++b)
      for (int a = -1; a <= 1; ++a) {
        const int ii = i + a, jj = j + b;
        if (ii < 0 || jj < 0 || ii >= w || jj >= h) continue;
        const int kk = jj * w + ii;
        if (!core_[kk] && values_[kk] > core_level) { core_[kk] = 1; stack_.push_back(kk); }
      }
  }
  if (!(f0 > 0)) return r;
  double cx = sx / f0, cy = sy / f0;
  Eigen::Matrix2d moments;
  moments << sxx / f0 - cx * cx, sxy / f0 - cx * cy, sxy / f0 - cx * cy, syy / f0 - cy * cy;
  const double lambda_max = std::max(0.0, Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(moments).eigenvalues()(1));
  const double radius = std::clamp(options_.aperture_sigmas * std::sqrt(lambda_max) + options_.aperture_pad_px, 2.0,
                                   options_.max_aperture_px);

  // 4. Iterated aperture centroid on the image (full-image coordinates); interlaced: the mean of the two
  //    fields' centroids (rows of even / odd image index).
  Vec2 estimate(window.x + cx, window.y + cy);
  const double r2 = radius * radius;
  const bool by_field = options_.interlaced_fields;
  auto aperture_inside = [&](const Vec2& centre) {
    const int u0 = static_cast<int>(std::floor(centre.x() - radius)), u1 = static_cast<int>(std::ceil(centre.x() + radius));
    const int v0 = static_cast<int>(std::floor(centre.y() - radius)), v1 = static_cast<int>(std::ceil(centre.y() + radius));
    return u0 >= 0 && v0 >= 0 && u1 < image.cols && v1 < image.rows;
  };
  for (int iteration = 0; iteration < options_.iterations; ++iteration) {
    if (!aperture_inside(estimate)) {
      r.status = DetectionStatus::kTruncated;
      return r;
    }
    const int u0 = static_cast<int>(std::floor(estimate.x() - radius)), u1 = static_cast<int>(std::ceil(estimate.x() + radius));
    const int v0 = static_cast<int>(std::floor(estimate.y() - radius)), v1 = static_cast<int>(std::ceil(estimate.y() + radius));
    double f[2] = {0, 0}, mx[2] = {0, 0}, my[2] = {0, 0};  // per row parity, offsets from the estimate
    for (int v = v0; v <= v1; ++v) {
      const unsigned char* row = image.ptr<unsigned char>(v);
      const double dy = v - estimate.y();
      const int parity = v & 1;
      for (int u = u0; u <= u1; ++u) {
        const double dx = u - estimate.x();
        if (dx * dx + dy * dy > r2) continue;
        const double wk = row[u] - background;
        f[parity] += wk; mx[parity] += wk * dx; my[parity] += wk * dy;
      }
    }
    if (by_field) {
      if (!(f[0] > 0 && f[1] > 0)) return r;
      estimate += 0.5 * Vec2(mx[0] / f[0] + mx[1] / f[1], my[0] / f[0] + my[1] / f[1]);
    } else {
      const double total = f[0] + f[1];
      if (!(total > 0)) return r;
      estimate += Vec2(mx[0] + mx[1], my[0] + my[1]) / total;
    }
  }
  if (!aperture_inside(estimate)) {
    r.status = DetectionStatus::kTruncated;
    return r;
  }

  // 5. At the estimate: flux, covariance Cov = Σ σ_i² d_i d_iᵀ / F² (interlaced: ¼ Σ_fields Cov_field), second
  //    moments, and the centroid offset inside the inner disc of radius inner_aperture_fraction·R.
  const double shot = options_.electrons_per_dn > 0 ? 1.0 / options_.electrons_per_dn : 0.0;
  const double var_read = sigma * sigma;
  const double inner_radius = std::max(options_.inner_aperture_fraction * radius, 1.5);
  double flux[2] = {0, 0}, flux_variance = 0, m20 = 0, m11 = 0, m02 = 0;
  double inner_f[2] = {0, 0}, inner_x[2] = {0, 0}, inner_y[2] = {0, 0}, inner_var[2] = {0, 0};
  Eigen::Matrix2d field_covariance[2] = {Eigen::Matrix2d::Zero(), Eigen::Matrix2d::Zero()};
  int count = 0, dark = 0;
  const double dark_level = -options_.clutter_snr * sigma;
  {
    const int u0 = static_cast<int>(std::floor(estimate.x() - radius)), u1 = static_cast<int>(std::ceil(estimate.x() + radius));
    const int v0 = static_cast<int>(std::floor(estimate.y() - radius)), v1 = static_cast<int>(std::ceil(estimate.y() + radius));
    for (int v = v0; v <= v1; ++v) {
      const unsigned char* row = image.ptr<unsigned char>(v);
      const double dy = v - estimate.y();
      const int parity = by_field ? (v & 1) : 0;
      for (int u = u0; u <= u1; ++u) {
        const double dx = u - estimate.x();
        if (dx * dx + dy * dy > r2) continue;
        const double wk = row[u] - background;
        const double var = var_read + std::max(wk, 0.0) * shot;
        flux[parity] += wk;
        flux_variance += var;
        dark += wk < dark_level ? 1 : 0;
        Eigen::Matrix2d& c = field_covariance[parity];
        c(0, 0) += var * dx * dx; c(0, 1) += var * dx * dy; c(1, 1) += var * dy * dy;
        m20 += wk * dx * dx; m11 += wk * dx * dy; m02 += wk * dy * dy;
        // Inner disc with an anti-aliased edge (share of the pixel inside, to first order): a hard edge on a
        // pixel grid is not symmetric about a fractional centre and would bias the inner centroid.
        const double a = std::clamp(inner_radius - std::sqrt(dx * dx + dy * dy) + 0.5, 0.0, 1.0);
        if (a > 0) {
          inner_f[parity] += a * wk; inner_x[parity] += a * wk * dx; inner_y[parity] += a * wk * dy;
          inner_var[parity] += a * a * var * (dx * dx + dy * dy);
        }
        ++count;
      }
    }
  }
  const int fields = by_field ? 2 : 1;
  const double total_flux = flux[0] + flux[1];
  if (!(total_flux > 0) || (by_field && !(flux[0] > 0 && flux[1] > 0))) return r;
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Zero();
  Vec2 inner_offset = Vec2::Zero();
  double inner_variance = 0;
  bool inner_ok = true;
  for (int p = 0; p < fields; ++p) {
    field_covariance[p](1, 0) = field_covariance[p](0, 1);
    covariance += field_covariance[p] / (flux[p] * flux[p] * fields * fields);
    inner_ok = inner_ok && inner_f[p] > 0;
    if (inner_f[p] > 0) {
      inner_offset += Vec2(inner_x[p], inner_y[p]) / (inner_f[p] * fields);
      inner_variance += inner_var[p] / (inner_f[p] * inner_f[p] * fields * fields);
    }
  }
  Eigen::Matrix2d second;
  second << m20 / total_flux, m11 / total_flux, m11 / total_flux, m02 / total_flux;
  r.second_moments = second;
  // Asymmetry: the image of a sphere through a symmetric PSF, blurred by a uniform motion, is centrally
  // symmetric, and every symmetric weighting centred on it has the same centroid. Light of a neighbour (or a
  // partial occlusion) shifts the full-aperture centroid more than the inner one.
  r.asymmetry = inner_ok ? inner_offset.norm() : std::numeric_limits<double>::infinity();
  // Its noise per axis, bounded by the inner and the full centroid's noises added in quadrature.
  const double asymmetry_sigma = std::sqrt(0.5 * inner_variance + 0.5 * covariance.trace());
  const double asymmetry_limit = std::max(options_.asymmetry_limit_px, options_.asymmetry_snr * asymmetry_sigma);
  const double flux_total = total_flux;

  // 6. Blend: a peak of another blob whose light reaches the aperture: outside the core, or inside it but
  //    separated from the chosen peak by a significant saddle of the 3×3 mean. Else asymmetry.
  r.status = dark > options_.max_clutter_pixels ? DetectionStatus::kClutter
            : r.asymmetry > asymmetry_limit       ? DetectionStatus::kAsymmetric
                                                  : DetectionStatus::kFound;
  const double reach = radius + options_.blend_margin_px;
  const int chosen = peak_j * w + peak_i;
  for (const int k : peaks_) {
    if (k == chosen) continue;
    const Vec2 p(window.x + k % w, window.y + k / w);
    if ((p - estimate).squaredNorm() > reach * reach) continue;
    if (!core_[k]) {
      r.status = DetectionStatus::kBlended;
      break;
    }
    const int qi = k % w, qj = k / w;
    const int steps = std::max(std::abs(qi - peak_i), std::abs(qj - peak_j));
    float saddle = means_[k];
    for (int step = 1; step < steps; ++step) {
      const int i = static_cast<int>(std::lround(peak_i + static_cast<double>(qi - peak_i) * step / steps));
      const int j = static_cast<int>(std::lround(peak_j + static_cast<double>(qj - peak_j) * step / steps));
      saddle = std::min(saddle, means_[j * w + i]);
    }
    if (means_[k] - saddle >= std::max(options_.saddle_snr * sigma / 3.0, options_.saddle_fraction * means_[k])) {
      r.status = DetectionStatus::kBlended;
      break;
    }
  }
  r.pixel = estimate;
  r.aperture_px = radius;
  r.covariance = covariance;
  r.flux_dn = flux_total;
  r.snr = flux_total / std::sqrt(std::max(flux_variance, 1e-300));
  r.pixel_count = count;
  return r;
}

const std::vector<BlobCandidate>& SubpixelDetector::find_blobs(const cv::Mat& image) {
  if (image.type() != CV_8UC1) throw std::invalid_argument("detector needs an 8-bit single-channel image");
  blobs_.clear();
  if (image.empty()) return blobs_;
  // Histogram median and MAD.
  std::array<int, 256> histogram{};
  for (int v = 0; v < image.rows; ++v) {
    const unsigned char* row = image.ptr<unsigned char>(v);
    for (int u = 0; u < image.cols; ++u) ++histogram[row[u]];
  }
  const long total = static_cast<long>(image.rows) * image.cols;
  auto quantile_index = [&](const std::array<int, 256>& h) {
    long cumulative = 0;
    for (int k = 0; k < 256; ++k) {
      cumulative += h[k];
      if (2 * cumulative >= total) return k;
    }
    return 255;
  };
  const int median = quantile_index(histogram);
  std::array<int, 256> deviations{};
  for (int k = 0; k < 256; ++k) deviations[std::abs(k - median)] += histogram[k];
  const double sigma = std::max(kMadToSigma * quantile_index(deviations), kQuantisationSigma * 2);
  const double threshold = median + std::max(options_.min_snr * sigma, options_.min_contrast_dn);
  // 8-connected components of the pixels above the threshold, by flood fill from each unvisited one (the
  // mask is sparse: a scan of the image plus work proportional to the blob pixels).
  const int level = static_cast<int>(std::floor(threshold));
  mask_.create(image.rows, image.cols, CV_8U);
  mask_.setTo(cv::Scalar(0));
  for (int v = 0; v < image.rows; ++v) {
    const unsigned char* row = image.ptr<unsigned char>(v);
    unsigned char* seen = mask_.ptr<unsigned char>(v);
    for (int u = 0; u < image.cols; ++u) {
      if (row[u] <= level || seen[u]) continue;
      double f = 0, mx = 0, my = 0;
      int area = 0;
      stack_.clear();
      stack_.push_back(v * image.cols + u);
      seen[u] = 1;
      while (!stack_.empty()) {
        const int k = stack_.back();
        stack_.pop_back();
        const int x = k % image.cols, y = k / image.cols;
        const double wk = image.at<unsigned char>(y, x) - median;
        f += wk; mx += wk * x; my += wk * y;
        ++area;
        for (int b = -1; b <= 1; ++b) {
          const int yy = y + b;
          if (yy < 0 || yy >= image.rows) continue;
          const unsigned char* next = image.ptr<unsigned char>(yy);
          unsigned char* marks = mask_.ptr<unsigned char>(yy);
          for (int a = -1; a <= 1; ++a) {
            const int xx = x + a;
            if (xx < 0 || xx >= image.cols || marks[xx] || next[xx] <= level) continue;
            marks[xx] = 1;
            stack_.push_back(yy * image.cols + xx);
          }
        }
      }
      if (area >= 2 && f > 0) blobs_.push_back(BlobCandidate{Vec2(mx / f, my / f), f, area});
    }
  }
  std::sort(blobs_.begin(), blobs_.end(), [](const BlobCandidate& a, const BlobCandidate& b) { return a.flux_dn > b.flux_dn; });
  return blobs_;
}

}  // namespace tiptrack::vision
