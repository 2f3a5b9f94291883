// The thesis tip detector (thesis §3.2, §3.3.4); the steps are numbered as in detect_thesis.hpp.
#include "tiptrack/vision/detect_thesis.hpp"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace tiptrack::vision {

void ThesisDetectorOptions::validate() const {
  if (!(unsharp_lambda > 0)) throw std::invalid_argument("thesis unsharp_lambda must be > 0 (eq. 3.9)");
  if (!(saturation_fraction >= 0 && saturation_fraction < 0.5)) throw std::invalid_argument("thesis saturation_fraction must be in [0, 0.5)");
  if (!(initial_threshold_fraction > 0 && initial_threshold_fraction <= 1)) throw std::invalid_argument("thesis initial_threshold_fraction must be in (0, 1]");
  if (!(threshold_step > 0 && threshold_step < 1)) throw std::invalid_argument("thesis threshold_step must be in (0, 1)");
  if (!(min_threshold_fraction > 0 && min_threshold_fraction <= initial_threshold_fraction)) throw std::invalid_argument("thesis min_threshold_fraction must be in (0, initial]");
  if (min_boundary_pixels < 1) throw std::invalid_argument("thesis min_boundary_pixels must be >= 1");
}

ThesisDetector::ThesisDetector(const ThesisDetectorOptions& options) : options_(options) {
  options_.validate();
  kernel_ = cv::getStructuringElement(cv::MORPH_RECT, cv::Size(3, 3));
  // v = u + λ(u − ¼ Σ 4-neighbours) as one 3×3 kernel (thesis eq. 3.9–3.10).
  const float l = static_cast<float>(options_.unsharp_lambda);
  unsharp_kernel_ = (cv::Mat_<float>(3, 3) << 0, -l / 4, 0, -l / 4, 1 + l, -l / 4, 0, -l / 4, 0);
}

MarkerDetection ThesisDetector::detect(const cv::Mat& image, const cv::Rect& requested) {
  if (image.type() != CV_8UC1) throw std::invalid_argument("detector needs an 8-bit single-channel image");
  MarkerDetection r;
  const cv::Rect window = requested & cv::Rect(0, 0, image.cols, image.rows);
  r.window = window;
  r.status = DetectionStatus::kLowContrast;
  if (window.width < 7 || window.height < 7) return r;
  const cv::Mat source = image(window);

  // 1. 3×3 average.
  cv::blur(source, averaged_, cv::Size(3, 3), cv::Point(-1, -1), cv::BORDER_REPLICATE);
  averaged_.convertTo(sharpened_, CV_32F);  // reuse as float scratch
  // 2. Unsharp masking.
  cv::filter2D(sharpened_, adjusted_, CV_32F, unsharp_kernel_, cv::Point(-1, -1), 0, cv::BORDER_REPLICATE);
  std::swap(sharpened_, adjusted_);
  // 3. Contrast adjustment: [q, 1 − q] percentiles → [0, 255], saturated.
  sorted_.assign(sharpened_.begin<float>(), sharpened_.end<float>());
  const std::size_t n = sorted_.size();
  const std::size_t lo_k = static_cast<std::size_t>(options_.saturation_fraction * (n - 1));
  const std::size_t hi_k = n - 1 - lo_k;
  std::nth_element(sorted_.begin(), sorted_.begin() + static_cast<std::ptrdiff_t>(lo_k), sorted_.end());
  const float low = sorted_[lo_k];
  std::nth_element(sorted_.begin(), sorted_.begin() + static_cast<std::ptrdiff_t>(hi_k), sorted_.end());
  const float high = sorted_[hi_k];
  if (!(high - low > 1e-3f)) return r;
  sharpened_.convertTo(adjusted_, CV_32F, 255.0 / (high - low), -255.0 * low / (high - low));
  cv::min(adjusted_, 255.0, adjusted_);
  cv::max(adjusted_, 0.0, adjusted_);
  // 4. Sobel gradient magnitude.
  cv::Sobel(adjusted_, gx_, CV_32F, 1, 0, 3, 1, 0, cv::BORDER_REPLICATE);
  cv::Sobel(adjusted_, gy_, CV_32F, 0, 1, 3, 1, 0, cv::BORDER_REPLICATE);
  cv::magnitude(gx_, gy_, magnitude_);
  double max_magnitude = 0;
  cv::minMaxLoc(magnitude_, nullptr, &max_magnitude);
  sorted_.assign(magnitude_.begin<float>(), magnitude_.end<float>());
  std::nth_element(sorted_.begin(), sorted_.begin() + static_cast<std::ptrdiff_t>(n / 2), sorted_.end());
  const double median_magnitude = sorted_[n / 2];
  r.peak_dn = max_magnitude;
  r.noise_dn = median_magnitude;
  if (!(max_magnitude > options_.min_gradient_snr * std::max(median_magnitude, 1e-6))) return r;

  // 5–7. Recursive threshold, opening then closing, 8-connected boundary.
  r.status = DetectionStatus::kNoBoundary;
  for (double fraction = options_.initial_threshold_fraction; fraction >= options_.min_threshold_fraction - 1e-12;
       fraction *= 1.0 - options_.threshold_step) {
    cv::compare(magnitude_, fraction * max_magnitude, edges_, cv::CMP_GT);
    cv::morphologyEx(edges_, opened_, cv::MORPH_OPEN, kernel_, cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, cv::Scalar(0));
    cv::morphologyEx(opened_, closed_, cv::MORPH_CLOSE, kernel_, cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, cv::Scalar(0));
    cv::findContours(closed_, contours_, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
    int best = -1;
    double best_area = -1;
    for (std::size_t c = 0; c < contours_.size(); ++c) {
      if (static_cast<int>(contours_[c].size()) < options_.min_boundary_pixels) continue;
      const double area = cv::contourArea(contours_[c]);
      if (area > best_area) { best_area = area; best = static_cast<int>(c); }
    }
    if (best < 0) continue;
    // Mean of the boundary pixels. CHAIN_APPROX_NONE lists each boundary pixel once for a closed boundary
    // (pixels of one-pixel-wide parts are listed on both passes, as a border follower visits them).
    const std::vector<cv::Point>& boundary = contours_[static_cast<std::size_t>(best)];
    double sx = 0, sy = 0;
    for (const cv::Point& p : boundary) { sx += p.x; sy += p.y; }
    r.status = DetectionStatus::kFound;
    r.pixel = Vec2(window.x + sx / boundary.size(), window.y + sy / boundary.size());
    r.pixel_count = static_cast<int>(boundary.size());
    r.threshold = fraction;
    return r;
  }
  return r;
}

}  // namespace tiptrack::vision
