// Sub-pixel marker detector: background-subtracted intensity-weighted centroid (detect_subpixel.hpp).
#include "tiptrack/vision/detect_subpixel.hpp"

#include <Eigen/Eigenvalues>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <array>
#include <cmath>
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

  // 1. Background and noise from the border ring.
  border_.clear();
  for (int i = 0; i < w; ++i) {
    border_.push_back(image.at<unsigned char>(window.y, window.x + i));
    border_.push_back(image.at<unsigned char>(window.y + h - 1, window.x + i));
  }
  for (int j = 1; j < h - 1; ++j) {
    border_.push_back(image.at<unsigned char>(window.y + j, window.x));
    border_.push_back(image.at<unsigned char>(window.y + j, window.x + w - 1));
  }
  const double background = median_of(border_);
  for (float& value : border_) value = std::abs(value - static_cast<float>(background));
  const double sigma = std::max(kMadToSigma * median_of(border_), kQuantisationSigma);
  r.background_dn = background;
  r.noise_dn = sigma;

  // 2. Peak of the 3×3 mean.
  values_.resize(static_cast<std::size_t>(w) * h);
  for (int j = 0; j < h; ++j) {
    const unsigned char* row = image.ptr<unsigned char>(window.y + j) + window.x;
    for (int i = 0; i < w; ++i) values_[j * w + i] = static_cast<float>(row[i] - background);
  }
  double peak = -1e300;
  int peak_i = 0, peak_j = 0;
  for (int j = 1; j < h - 1; ++j) {
    for (int i = 1; i < w - 1; ++i) {
      double s = 0;
      for (int b = -1; b <= 1; ++b)
        for (int a = -1; a <= 1; ++a) s += values_[(j + b) * w + i + a];
      if (s > peak) { peak = s; peak_i = i; peak_j = j; }
    }
  }
  peak /= 9.0;
  r.peak_dn = peak;
  if (peak < std::max(options_.min_snr * sigma / 3.0, options_.min_contrast_dn)) return r;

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
  r.second_moments = moments;
  const double lambda_max = std::max(0.0, Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(moments).eigenvalues()(1));
  const double radius = std::clamp(options_.aperture_sigmas * std::sqrt(lambda_max) + options_.aperture_pad_px, 2.0,
                                   options_.max_aperture_px);

  // 4–5. Iterated aperture centroid on the image (full-image coordinates), covariance from the noise.
  Vec2 estimate(window.x + cx, window.y + cy);
  const double shot = options_.electrons_per_dn > 0 ? 1.0 / options_.electrons_per_dn : 0.0;
  const double var_read = sigma * sigma;
  double flux = 0;
  int count = 0;
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Zero();
  double flux_variance = 0;
  for (int iteration = 0; iteration < options_.iterations; ++iteration) {
    const int u0 = static_cast<int>(std::floor(estimate.x() - radius)), u1 = static_cast<int>(std::ceil(estimate.x() + radius));
    const int v0 = static_cast<int>(std::floor(estimate.y() - radius)), v1 = static_cast<int>(std::ceil(estimate.y() + radius));
    if (u0 < 0 || v0 < 0 || u1 >= image.cols || v1 >= image.rows) {
      r.status = DetectionStatus::kTruncated;
      return r;
    }
    const double r2 = radius * radius;
    double f = 0, mx = 0, my = 0;
    count = 0;
    for (int v = v0; v <= v1; ++v) {
      const unsigned char* row = image.ptr<unsigned char>(v);
      const double dy = v - estimate.y();
      for (int u = u0; u <= u1; ++u) {
        const double dx = u - estimate.x();
        if (dx * dx + dy * dy > r2) continue;
        const double wk = row[u] - background;
        f += wk; mx += wk * u; my += wk * v;
        ++count;
      }
    }
    if (!(f > 0)) return r;
    const Vec2 next(mx / f, my / f);
    flux = f;
    // Covariance at this estimate: Cov = Σ σ_i² d_i d_iᵀ / F².
    covariance.setZero();
    flux_variance = 0;
    for (int v = v0; v <= v1; ++v) {
      const unsigned char* row = image.ptr<unsigned char>(v);
      for (int u = u0; u <= u1; ++u) {
        const double dx0 = u - estimate.x(), dy0 = v - estimate.y();
        if (dx0 * dx0 + dy0 * dy0 > r2) continue;
        const double wk = row[u] - background;
        const double var = var_read + std::max(wk, 0.0) * shot;
        const Eigen::Vector2d d(u - next.x(), v - next.y());
        covariance += var * d * d.transpose();
        flux_variance += var;
      }
    }
    covariance /= f * f;
    estimate = next;
  }
  r.status = DetectionStatus::kFound;
  r.pixel = estimate;
  r.covariance = covariance;
  r.flux_dn = flux;
  r.snr = flux / std::sqrt(std::max(flux_variance, 1e-300));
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
  cv::threshold(image, mask_, std::floor(threshold), 255, cv::THRESH_BINARY);
  const int labels = cv::connectedComponentsWithStats(mask_, labels_, stats_, centroids_, 8, CV_32S);
  for (int label = 1; label < labels; ++label) {
    const int area = stats_.at<int>(label, cv::CC_STAT_AREA);
    if (area < 2) continue;
    const int x = stats_.at<int>(label, cv::CC_STAT_LEFT), y = stats_.at<int>(label, cv::CC_STAT_TOP);
    const int bw = stats_.at<int>(label, cv::CC_STAT_WIDTH), bh = stats_.at<int>(label, cv::CC_STAT_HEIGHT);
    double f = 0, mx = 0, my = 0;
    for (int v = y; v < y + bh; ++v) {
      const int* lab = labels_.ptr<int>(v);
      const unsigned char* row = image.ptr<unsigned char>(v);
      for (int u = x; u < x + bw; ++u) {
        if (lab[u] != label) continue;
        const double wk = row[u] - median;
        f += wk; mx += wk * u; my += wk * v;
      }
    }
    if (f > 0) blobs_.push_back(BlobCandidate{Vec2(mx / f, my / f), f, area});
  }
  std::sort(blobs_.begin(), blobs_.end(), [](const BlobCandidate& a, const BlobCandidate& b) { return a.flux_dn > b.flux_dn; });
  return blobs_;
}

}  // namespace tiptrack::vision
