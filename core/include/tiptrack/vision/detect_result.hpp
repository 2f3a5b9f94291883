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
  kNotTracked,    ///< tracker: lost and the full-frame search found no candidate
};

const char* to_string(DetectionStatus status);

struct MarkerDetection {
  DetectionStatus status = DetectionStatus::kNotTracked;
  Vec2 pixel = Vec2::Constant(std::numeric_limits<double>::quiet_NaN());  ///< estimate, px (OpenCV convention)
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Constant(std::numeric_limits<double>::quiet_NaN());  ///< px²
  Eigen::Matrix2d second_moments = Eigen::Matrix2d::Zero();  ///< intensity-weighted blob moments, px²
  double flux_dn = 0;        ///< background-subtracted sum over the aperture, DN·px
  double peak_dn = 0;        ///< peak above background (3×3 mean), DN
  double background_dn = 0;
  double noise_dn = 0;       ///< per-pixel σ of the background, DN
  double snr = 0;            ///< flux / its standard deviation
  int pixel_count = 0;       ///< pixels used in the estimate (aperture or boundary)
  double threshold = 0;      ///< thesis pipeline: final gradient threshold (fraction of the window maximum)
  cv::Rect window;           ///< search window used, px
  bool acquired = false;     ///< tracker: this result came from a full-frame search

  bool found() const { return status == DetectionStatus::kFound; }
};

/// Window of size `size` centred (rounded) on `centre`, shifted to lie inside an image of `image_size`
/// (clipped if the image is smaller).
cv::Rect centred_window(const Vec2& centre, cv::Size size, cv::Size image_size);

}  // namespace tiptrack::vision
