#pragma once
// Sub-pixel marker detector (TipTrack's default): background-subtracted intensity-weighted centroid in an
// adaptive circular aperture, with a covariance from the pixel noise.
//
// In a window:
//  1. Background b and noise σ from the window's border ring: median and 1.4826·MAD.
//  2. Peak: the maximum of the 3×3 mean. Not found (kLowContrast) unless peak − b ≥ max(min_snr·σ/3,
//     min_contrast_dn) — the 3×3 mean has σ/3.
//  3. Core: the 8-connected set of pixels around the peak with I − b > core_snr·σ; its second moments M set the
//     aperture radius R = aperture_sigmas·√λ_max(M) + aperture_pad_px (bounded by max_aperture_px).
//  4. Centroid x̂ = Σ w_i x_i / Σ w_i with w_i = I_i − b over pixels within R of the current estimate (negative
//     weights kept: noise stays zero-mean, no clipping bias), iterated `iterations` times from the core centroid.
//  5. Covariance (first order, independent pixels): Cov(x̂) = Σ σ_i² (x_i − x̂)(x_i − x̂)ᵀ / F², F = Σ w_i,
//     σ_i² = σ² + max(w_i, 0)/g (g = electrons_per_dn if known, else read-out noise only). SNR = F/√Σσ_i².
// Truncation: if the aperture reaches past the image border the result is kTruncated.
// What it estimates: the intensity centroid of the blob image. For a sphere it equals the projection of the
// centre to < 0.005 px (render_frame.hpp); with motion blur it is the time-average of the image position over
// the exposure, i.e. the image at mid-exposure for a constant image velocity (error a·E²/24 otherwise).
#include "tiptrack/vision/detect_result.hpp"

#include <opencv2/core.hpp>

#include <vector>

namespace tiptrack::vision {

struct SubpixelDetectorOptions {
  double min_snr = 8.0;           ///< peak (3×3 mean) above background, in σ of a single pixel
  double min_contrast_dn = 6.0;
  double core_snr = 4.0;
  double aperture_sigmas = 3.0;
  double aperture_pad_px = 1.5;
  double max_aperture_px = 12.0;
  int iterations = 3;
  double electrons_per_dn = 0.0;  ///< g for the shot-noise term of the covariance; 0 = unknown (omit)
  void validate() const;
};

/// A blob found by the full-frame search.
struct BlobCandidate {
  Vec2 centroid = Vec2::Zero();
  double flux_dn = 0;
  int area = 0;
};

class SubpixelDetector {
 public:
  explicit SubpixelDetector(const SubpixelDetectorOptions& options = {});
  const SubpixelDetectorOptions& options() const { return options_; }

  /// Detects the marker nearest the peak in `window` of the 8-bit image.
  MarkerDetection detect(const cv::Mat& image, const cv::Rect& window);

  /// Full-frame search: background/noise from the image histogram, threshold at b + max(min_snr·σ,
  /// min_contrast), 8-connected blobs of ≥ 2 pixels, sorted by flux (largest first).
  const std::vector<BlobCandidate>& find_blobs(const cv::Mat& image);

 private:
  SubpixelDetectorOptions options_;
  std::vector<float> border_;
  std::vector<float> values_;        ///< window pixels minus background
  std::vector<unsigned char> core_;  ///< flood-fill marks
  std::vector<int> stack_;
  std::vector<BlobCandidate> blobs_;
  cv::Mat mask_, labels_, stats_, centroids_;
};

}  // namespace tiptrack::vision
