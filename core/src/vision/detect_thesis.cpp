// The thesis tip detector (thesis §3.2, §3.3.4); the steps are numbered as in detect_thesis.hpp.
#include "tiptrack/vision/detect_thesis.hpp"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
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

void ThesisDetector::morphology_3x3(const cv::Mat& in, cv::Mat* out, bool dilate) {
  // Separable: a 3-wide pass along the rows, then along the columns; outside the window counts as 0.
  // Erosion keeps a pixel iff all its neighbours are set (AND), dilation iff any is (OR).
  const int w = in.cols, h = in.rows;
  line_.create(h, w, CV_8U);
  out->create(h, w, CV_8U);
  for (int v = 0; v < h; ++v) {
    const unsigned char* r = in.ptr<unsigned char>(v);
    unsigned char* o = line_.ptr<unsigned char>(v);
    for (int u = 0; u < w; ++u) {
      const unsigned char left = u > 0 ? r[u - 1] : 0, right = u + 1 < w ? r[u + 1] : 0;
      o[u] = dilate ? (left | r[u] | right) : (left & r[u] & right);
    }
  }
  for (int v = 0; v < h; ++v) {
    const unsigned char* mid = line_.ptr<unsigned char>(v);
    const unsigned char* up = v > 0 ? line_.ptr<unsigned char>(v - 1) : nullptr;
    const unsigned char* down = v + 1 < h ? line_.ptr<unsigned char>(v + 1) : nullptr;
    unsigned char* o = out->ptr<unsigned char>(v);
    for (int u = 0; u < w; ++u) {
      const unsigned char a = up ? up[u] : 0, c = down ? down[u] : 0;
      o[u] = dilate ? (a | mid[u] | c) : (a & mid[u] & c);
    }
  }
}

cv::Point ThesisDetector::bright_peak_nearest_centre(const cv::Mat& averaged, MarkerDetection* r) {
  // "Bright": at least max(5·1.4826·MAD, 3 DN) above the window's median (a dimmer marker beside a brighter
  // one still counts; the 3×3 mean of the noise stays well below).
  sorted_bytes_.assign(averaged.begin<unsigned char>(), averaged.end<unsigned char>());
  const auto mid = sorted_bytes_.begin() + static_cast<std::ptrdiff_t>(sorted_bytes_.size() / 2);
  std::nth_element(sorted_bytes_.begin(), mid, sorted_bytes_.end());
  const int median = *mid;
  for (unsigned char& v : sorted_bytes_) v = static_cast<unsigned char>(std::abs(v - median));
  std::nth_element(sorted_bytes_.begin(), mid, sorted_bytes_.end());
  const double level = median + std::max(5.0 * 1.4826 * *mid, 3.0);
  r->background_dn = median;
  r->noise_dn = 1.4826 * *mid;
  double max_value = 0;
  cv::Point max_location;
  cv::minMaxLoc(averaged, nullptr, &max_value, nullptr, &max_location);
  const double ci = 0.5 * (averaged.cols - 1), cj = 0.5 * (averaged.rows - 1);
  double nearest = std::numeric_limits<double>::infinity();
  cv::Point best = max_location;
  bright_peaks_.clear();
  for (int j = 0; j < averaged.rows; ++j) {
    const unsigned char* row = averaged.ptr<unsigned char>(j);
    for (int i = 0; i < averaged.cols; ++i) {
      if (row[i] < level) continue;
      bool local_max = true;
      for (int b = -1; b <= 1 && local_max; ++b)
        for (int a = -1; a <= 1; ++a) {
          const int ii = i + a, jj = j + b;
          if (ii < 0 || jj < 0 || ii >= averaged.cols || jj >= averaged.rows) continue;
          local_max = local_max && averaged.at<unsigned char>(jj, ii) <= row[i];
        }
      if (!local_max) continue;
      bright_peaks_.emplace_back(i, j);
      const double d = (i - ci) * (i - ci) + (j - cj) * (j - cj);
      if (d < nearest) { nearest = d; best = cv::Point(i, j); }
    }
  }
  r->peak_dn = averaged.at<unsigned char>(best) - median;
  return best;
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
  // BORDER_ISOLATED: the window is the image (as the thesis' cropped mask, and as OpenCV's Python API sees a
  // numpy slice), not a view into a larger one.
  cv::blur(source, averaged_, cv::Size(3, 3), cv::Point(-1, -1), cv::BORDER_REPLICATE | cv::BORDER_ISOLATED);
  // The tip to be enclosed (step 7): the bright local maximum of the average nearest the window centre.
  const cv::Point tip = bright_peak_nearest_centre(averaged_, &r);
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
  if (!(max_magnitude > options_.min_gradient_snr * std::max(median_magnitude, 1e-6))) return r;

  // 5–7. Recursive threshold, opening then closing, 8-connected boundary.
  r.status = DetectionStatus::kNoBoundary;
  bool has_previous = false, has_closed = false;
  for (double fraction = options_.initial_threshold_fraction; fraction >= options_.min_threshold_fraction - 1e-12;
       fraction *= 1.0 - options_.threshold_step) {
    cv::compare(magnitude_, fraction * max_magnitude, edges_, cv::CMP_GT);
    // The threshold only falls: an unchanged edge image gives the same (failed) boundary search.
    if (has_previous && std::equal(edges_.datastart, edges_.dataend, previous_edges_.datastart)) continue;
    edges_.copyTo(previous_edges_);
    has_previous = true;
    // Opening then closing (3×3 square, outside the window = 0), as cv::morphologyEx with BORDER_CONSTANT 0
    // computes them; written out because on a 21×21 window OpenCV's per-call set-up costs more than the work.
    morphology_3x3(edges_, &scratch_, false);   // erode
    morphology_3x3(scratch_, &opened_, true);   // dilate
    morphology_3x3(opened_, &scratch_, true);   // dilate
    morphology_3x3(scratch_, &closed_, false);  // erode
    if (has_closed && std::equal(closed_.datastart, closed_.dataend, previous_closed_.datastart)) continue;
    closed_.copyTo(previous_closed_);
    has_closed = true;
    cv::findContours(closed_, contours_, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
    int best = -1;
    double best_area = -1;
    for (std::size_t c = 0; c < contours_.size(); ++c) {
      if (static_cast<int>(contours_[c].size()) < options_.min_boundary_pixels) continue;
      if (options_.boundary_must_enclose_tip) {
        // External boundaries are disjoint: at most one encloses the tip.
        if (cv::pointPolygonTest(contours_[c], cv::Point2f(tip), false) >= 0) { best = static_cast<int>(c); break; }
        continue;
      }
      const double area = cv::contourArea(contours_[c]);
      if (area > best_area) { best_area = area; best = static_cast<int>(c); }
    }
    if (best < 0) continue;
    // Mean of the boundary pixels. CHAIN_APPROX_NONE lists each boundary pixel once for a closed boundary
    // (pixels of one-pixel-wide parts are listed on both passes, as a border follower visits them).
    const std::vector<cv::Point>& boundary = contours_[static_cast<std::size_t>(best)];
    double sx = 0, sy = 0;
    for (const cv::Point& p : boundary) { sx += p.x; sy += p.y; }
    const Vec2 centre(sx / boundary.size(), sy / boundary.size());
    double extent_sq = 0;
    for (const cv::Point& p : boundary) extent_sq = std::max(extent_sq, (Vec2(p.x, p.y) - centre).squaredNorm());
    // Blend: the boundary also encloses another bright peak (two blobs merged into one boundary).
    r.status = DetectionStatus::kFound;
    for (const cv::Point& p : bright_peaks_) {
      const cv::Point d = p - tip;
      if (d.x * d.x + d.y * d.y > 4 && cv::pointPolygonTest(boundary, cv::Point2f(p), false) >= 0) r.status = DetectionStatus::kBlended;
    }
    r.pixel = Vec2(window.x + centre.x(), window.y + centre.y());
    r.aperture_px = std::sqrt(extent_sq) + 0.5;
    r.pixel_count = static_cast<int>(boundary.size());
    r.threshold = fraction;
    return r;
  }
  return r;
}

}  // namespace tiptrack::vision
