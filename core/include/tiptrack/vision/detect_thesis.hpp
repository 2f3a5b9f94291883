#pragma once
// The thesis tip detector, faithfully (thesis §3.2, §3.3.4), applied to a masking window:
//  1. 3×3 spatial average (thesis Fig. 34a, Fig. 55).
//  2. Unsharp masking v = u + λ·g, g = u − ¼[u(m−1,n) + u(m,n−1) + u(m+1,n) + u(m,n+1)]  (thesis eq. 3.9–3.10;
//     λ is not given in the thesis: λ = 1 by default).
//  3. Contrast adjustment (Fig. 57): linear stretch of the window's [1 %, 99 %] percentiles to [0, 255] with
//     saturation — MATLAB imadjust's default, which the thesis' toolbox work used.
//  4. Sobel pair and gradient magnitude √(g1² + g2²) (thesis eq. 3.11–3.12, Fig. 35a).
//  5. Recursive thresholding: edge = magnitude > T with T = 80 % of the window's maximum magnitude ("pixels
//     above 80 % of the value of all pixels"); if no tip boundary is found, "the previous threshold is reduced
//     by 5 %" (read as relative: T ← 0.95·T) and the steps 6–7 are repeated, down to min_threshold_fraction
//     of the maximum (not given in the thesis; 0.05, 55 steps: a ~1 px tip is enclosed only below ≈ 0.2).
//  6. Opening followed by closing of the edge image (3×3 square structuring element, thesis eq. 3.13–3.15).
//  7. 8-connected boundary extraction (Suzuki–Abe border following of the outer boundaries). The threshold is
//     "appropriate" when "the boundary detection technique can identify the boundary of the tool tip": an
//     outer boundary of ≥ min_boundary_pixels pixels that encloses the tip, taken as the bright local maximum
//     of the step-1 average nearest the window centre (at least max(5·1.4826·MAD, 3 DN) above the window's
//     median; the window is centred on the tip's expected position, and another marker may share it). With boundary_must_enclose_tip = false any
//     boundary counts and the largest is taken (the literal reading): on a tip of ~1 px radius the 80 %
//     threshold then stops at the first 3×3 chunk of edge that survives the opening, on one side of the tip,
//     and the estimate is biased by ≈ 1–2 px.
// Position estimate: the mean of the boundary pixels of the tip (the thesis re-centres the mask "to keep the
// tool tip in the middle of the window", i.e. on the boundary's centre), in full-image pixel coordinates.
// Blend (not in the thesis, which had one marker): if the tip's boundary also encloses another bright local
// maximum more than 2 px from the tip, two blobs have merged into one boundary and the result is kBlended
// (the estimate is kept for the tracker, which reports not found).
// Not found: kLowContrast if the window's maximum magnitude is below min_gradient_snr times its median (no
// edge stands out of the noise), kNoBoundary if the threshold reaches its floor.
#include "tiptrack/vision/detect_result.hpp"

#include <opencv2/core.hpp>

#include <vector>

namespace tiptrack::vision {

struct ThesisDetectorOptions {
  double unsharp_lambda = 1.0;           ///< λ of eq. 3.9
  double saturation_fraction = 0.01;     ///< imadjust's stretchlim tails
  double initial_threshold_fraction = 0.80;
  double threshold_step = 0.05;          ///< T ← (1 − step)·T
  double min_threshold_fraction = 0.05;  ///< floor of the recursion (not in the thesis)
  int min_boundary_pixels = 6;
  bool boundary_must_enclose_tip = true;  ///< step 7 (false: any boundary, the largest)
  double min_gradient_snr = 6.0;
  void validate() const;
};

class ThesisDetector {
 public:
  explicit ThesisDetector(const ThesisDetectorOptions& options = {});
  const ThesisDetectorOptions& options() const { return options_; }
  /// Runs the pipeline on `window` of the 8-bit image (pass the whole image rectangle for a full-frame search).
  MarkerDetection detect(const cv::Mat& image, const cv::Rect& window);

 private:
  /// Also sets r's background_dn, noise_dn (median and 1.4826·MAD of the average) and peak_dn (the peak's
  /// height above the median).
  cv::Point bright_peak_nearest_centre(const cv::Mat& averaged, MarkerDetection* r);
  /// 3×3 square erosion or dilation of a 0/255 image, outside = 0 (cv::morphologyEx with BORDER_CONSTANT 0).
  void morphology_3x3(const cv::Mat& in, cv::Mat* out, bool dilate);

  ThesisDetectorOptions options_;
  cv::Mat averaged_, sharpened_, adjusted_, gx_, gy_, magnitude_, edges_, opened_, closed_, kernel_, unsharp_kernel_,
      scratch_, previous_closed_, previous_edges_, line_;
  std::vector<float> sorted_;
  std::vector<unsigned char> sorted_bytes_;
  std::vector<cv::Point> bright_peaks_;
  std::vector<std::vector<cv::Point>> contours_;
};

}  // namespace tiptrack::vision
