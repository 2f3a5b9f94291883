#pragma once
// The result of one marker detection, common to the thesis pipeline and the sub-pixel detector.
#include "tiptrack/vision/camera_model.hpp"

#include <opencv2/core.hpp>

#include <limits>

namespace tiptrack::vision {

enum class DetectionStatus {
  kFound = 0,
  kLowContrast,   ///< nothing above the noise-derived threshold in the window (occluded, out of view, dim)
  kNoBoundary,    ///< thesis pipeline: the recursive threshold reached its floor without a closed boundary
  kTruncated,     ///< the blob touches the image border: its centroid would be biased
  kFluxDrop,      ///< tracker: flux fell well below the tracked reference (partial occlusion suspected)
  kFluxJump,      ///< tracker: flux rose well above the tracked reference (another blob merged in)
  kNotTracked,    ///< tracker: lost and the full-frame search found no candidate
  kBlended,       ///< another blob's light reaches the aperture (detector, or frame set: another marker)
  kAsymmetric,    ///< sub-pixel: the blob is not centrally symmetric (a merged neighbour)
  kClutter,       ///< sub-pixel: the aperture holds pixels far below the background (an occluder's edge)
};

const char* to_string(DetectionStatus status);

struct MarkerDetection {
  DetectionStatus status = DetectionStatus::kNotTracked;
  Vec2 pixel = Vec2::Constant(std::numeric_limits<double>::quiet_NaN());  ///< estimate, px (OpenCV convention)
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Constant(std::numeric_limits<double>::quiet_NaN());  ///< px²
  Eigen::Matrix2d second_moments = Eigen::Matrix2d::Zero();  ///< intensity-weighted blob moments, px²
  double flux_dn = 0;        ///< background-subtracted sum over the aperture, DN·px
  double peak_dn = 0;        ///< peak of the 3×3 mean above the background, DN
  double background_dn = 0;
  double noise_dn = 0;       ///< per-pixel σ of the background, DN
  double snr = 0;            ///< flux / its standard deviation
  double asymmetry = 0;      ///< sub-pixel: |inner-disc centroid − estimate|, px (detect_subpixel.hpp step 5)
  int pixel_count = 0;       ///< pixels used in the estimate (aperture or boundary)
  double aperture_px = 0;    ///< radius of the pixels the estimate depends on: sub-pixel aperture, or the
                             ///< largest distance of a thesis boundary pixel from the estimate
  double threshold = 0;      ///< thesis pipeline: final gradient threshold (fraction of the window maximum)
  cv::Rect window;           ///< search window used, px
  bool acquired = false;     ///< tracker: this result came from a full-frame search

  bool found() const { return status == DetectionStatus::kFound; }
};

/// Window of size `size` centred (rounded) on `centre`, shifted to lie inside an image of `image_size`
/// (clipped if the image is smaller).
cv::Rect centred_window(const Vec2& centre, cv::Size size, cv::Size image_size);

}  // namespace tiptrack::vision
