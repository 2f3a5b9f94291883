#pragma once
// Sub-pixel marker detector (TipTrack's default): background-subtracted intensity-weighted centroid in an
// adaptive circular aperture, with a covariance from the pixel noise.
//
// In a window:
//  1. Background b and noise σ from the window's border ring: mean and standard deviation of the ring pixels
//     within 3·1.4826·MAD of their median (the median of 8-bit values is an integer, the clipped mean is not;
//     a background error δb biases the centroid by δb·Σ(x_i − x̂)/F, which is why it matters).  If the medians of
//     the ring's four sides differ by more than max(max_side_step_dn, 4·1.25σ/√n) (n pixels a side), the border
//     is not flat background (an occluder's or the board's edge crosses the window) → kClutter.
//  2. Peak: among the local maxima of the 3×3 mean with m − b ≥ max(min_snr·σ/3, min_contrast_dn) (the 3×3
//     mean has σ/3), the one nearest the window centre, so that a tracking window centred on the prediction
//     keeps its marker when another one enters the window. None → kLowContrast.
//  3. Core: the 8-connected set of pixels around the peak with I − b > core_snr·σ; its second moments M set the
//     aperture radius R = aperture_sigmas·√λ_max(M) + aperture_pad_px (bounded by max_aperture_px).
//  4. Centroid x̂ = Σ w_i x_i / Σ w_i with w_i = I_i − b over pixels within R of the current estimate (negative
//     weights kept: noise stays zero-mean, no clipping bias), iterated `iterations` times from the core centroid.
//     Interlaced frames (interlaced_fields): the two fields (even / odd rows) are exposed Δ = 1/59.94 s apart,
//     so a moving blob is combed; the plain centroid weights the fields by their flux, which depends on the
//     blob's vertical sub-pixel phase, and errs by (w_even − ½)·(motion over Δ). The mean of the two fields'
//     centroids, each over its rows of the aperture, estimates the image at the mid-point between the fields,
//     i.e. at the frame time (render_frame.hpp), whatever the phase. Each field samples every other row; the
//     sampling bias of a blob of σ ≈ 0.9 px at a 2-row pitch is ≈ 0.01 px. For the thesis tip (≥ 3 rows) the
//     fields' fluxes agree to ≈ 1 % and both estimates are equally good (0.049 px RMS over 271 interlaced
//     frames of camera 1); the option matters for blobs that cover fewer rows.
//  5. Covariance (first order, independent pixels): Cov(x̂) = Σ σ_i² (x_i − x̂)(x_i − x̂)ᵀ / F², F = Σ w_i,
//     σ_i² = σ² + max(w_i, 0)/g (g = electrons_per_dn if known, else read-out noise only). SNR = F/√Σσ_i².
//     Asymmetry: the image of a sphere through a symmetric PSF, blurred by a uniform motion, is centrally
//     symmetric about the true centre, so every symmetric weighting gives the same centroid. The offset of
//     the centroid inside the inner disc (radius max(inner_aperture_fraction·R, 1.5 px), anti-aliased edge)
//     from x̂ is zero up to noise; the light of a merged neighbour shifts the full aperture more than the
//     inner disc. (A partial occlusion of a blob no larger than the PSF mostly shifts it and keeps it
//     symmetric: the tracker's flux gate catches that, not this test.)
//     Offset > max(asymmetry_limit_px, asymmetry_snr·σ_inner) → kAsymmetric, σ_inner² = the per-axis variance
//     of the inner plus that of the full centroid (a bound: the two are positively correlated).
//     Clutter: more than max_clutter_pixels aperture pixels below b − clutter_snr·σ (for noise alone P ≈ 3e-5
//     each) means an edge of something darker than the background, e.g. an occluder, whose negative weights
//     push the centroid away from it by tenths of a pixel → kClutter.
//  6. Blend: the result is kBlended if another peak of step 2 lies within R + blend_margin_px of x̂ (another
//     blob's light reaches the aperture) and is either outside the core or separated from the chosen peak by
//     a saddle: the 3×3 mean along the segment between them dips below the other peak by ≥ max(saddle_snr·σ/3,
//     saddle_fraction·its height). A motion-blurred streak has no such dip (its noise peaks differ by ≈ σ/3).
//     `pixel` keeps the (biased) estimate so that a tracker can follow it; the tracker reports not found.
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
  bool interlaced_fields = false; ///< step 4: average the two fields' centroids (interlaced frames)
  double blend_margin_px = 3.0;   ///< reach of another blob's light beyond its peak (radius + 2.5σ_psf)
  double inner_aperture_fraction = 0.5;  ///< step 5 inner disc radius as a share of R
  double asymmetry_limit_px = 0.15;      ///< step 5 limit of the inner-disc centroid offset
  double asymmetry_snr = 5.0;            ///< step 5: the limit is at least this many σ of the offset
  double clutter_snr = 4.0;              ///< step 5: a pixel below b − clutter_snr·σ is "dark"
  int max_clutter_pixels = 2;            ///< step 5: more dark pixels in the aperture → kClutter
  double max_side_step_dn = 2.0;         ///< step 1: largest difference of the ring sides' medians
  double saddle_snr = 5.0;        ///< step 6 saddle depth in σ of the 3×3 mean
  double saddle_fraction = 0.25;  ///< step 6 saddle depth as a share of the other peak's height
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

  /// Detects the marker whose peak is nearest the centre of `window` of the 8-bit image.
  MarkerDetection detect(const cv::Mat& image, const cv::Rect& window);

  /// Full-frame search: background/noise from the image histogram, threshold at b + max(min_snr·σ,
  /// min_contrast), 8-connected blobs of ≥ 2 pixels, sorted by flux (largest first).
  const std::vector<BlobCandidate>& find_blobs(const cv::Mat& image);

 private:
  SubpixelDetectorOptions options_;
  std::vector<float> border_;
  std::vector<float> values_;        ///< window pixels minus background
  std::vector<float> means_;         ///< their 3×3 means (interior)
  std::vector<unsigned char> core_;  ///< flood-fill marks
  std::vector<int> stack_;
  std::vector<int> peaks_;           ///< local maxima of step 2 (window indices)
  std::vector<BlobCandidate> blobs_;
  cv::Mat mask_;                     ///< find_blobs: visited pixels
};

}  // namespace tiptrack::vision
