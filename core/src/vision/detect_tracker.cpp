// ROI tracker for one marker in one camera (detect_tracker.hpp).
#include "tiptrack/vision/detect_tracker.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>

namespace tiptrack::vision {

void TrackerOptions::validate() const {
  if (window_px < 7) throw std::invalid_argument("tracker window_px must be >= 7");
  if (acquisition_rank < 0) throw std::invalid_argument("tracker acquisition_rank must be >= 0");
  if (!(flux_drop_fraction >= 0 && flux_drop_fraction < 1)) throw std::invalid_argument("tracker flux_drop_fraction must be in [0, 1)");
  if (!(flux_reference_smoothing > 0 && flux_reference_smoothing <= 1)) throw std::invalid_argument("tracker flux_reference_smoothing must be in (0, 1]");
  subpixel.validate();
  thesis.validate();
}

MarkerTracker::MarkerTracker(const TrackerOptions& options)
    : options_(options), subpixel_(options.subpixel), thesis_(options.thesis) {
  options_.validate();
}

void MarkerTracker::start(const Vec2& pixel) {
  if (pixel.allFinite()) last_ = pixel; else last_.reset();
}

void MarkerTracker::reset() {
  last_.reset();
  reference_flux_ = 0.0;
}

MarkerDetection MarkerTracker::detect_in(const cv::Mat& image, const Vec2& centre) {
  const cv::Rect window = centred_window(centre, cv::Size(options_.window_px, options_.window_px), image.size());
  MarkerDetection d = options_.detector == DetectorKind::kSubpixel ? subpixel_.detect(image, window)
                                                                   : thesis_.detect(image, window);
  if (d.found() && options_.detector == DetectorKind::kSubpixel && reference_flux_ > 0 &&
      d.flux_dn < options_.flux_drop_fraction * reference_flux_) {
    d.status = DetectionStatus::kFluxDrop;
  }
  return d;
}

MarkerDetection MarkerTracker::acquire(const cv::Mat& image) {
  MarkerDetection d;
  d.status = DetectionStatus::kNotTracked;
  if (options_.detector == DetectorKind::kThesis) {
    const MarkerDetection full = thesis_.detect(image, cv::Rect(0, 0, image.cols, image.rows));
    if (full.found()) d = detect_in(image, full.pixel);
  } else {
    const std::vector<BlobCandidate>& blobs = subpixel_.find_blobs(image);
    const BlobCandidate* chosen = nullptr;
    if (reference_flux_ > 0) {
      // Re-acquisition: the blob whose flux is closest (in ratio) to the tracked reference, inside the gate.
      double best = std::numeric_limits<double>::infinity();
      for (const BlobCandidate& b : blobs) {
        const double ratio = std::abs(std::log(b.flux_dn / reference_flux_));
        if (b.flux_dn >= options_.flux_drop_fraction * reference_flux_ &&
            b.flux_dn * options_.flux_drop_fraction <= reference_flux_ && ratio < best) {
          best = ratio;
          chosen = &b;
        }
      }
    } else if (static_cast<std::size_t>(options_.acquisition_rank) < blobs.size()) {
      chosen = &blobs[static_cast<std::size_t>(options_.acquisition_rank)];
    }
    if (chosen) d = detect_in(image, chosen->centroid);
  }
  d.acquired = true;
  return d;
}

MarkerDetection MarkerTracker::track(const cv::Mat& image) {
  if (image.type() != CV_8UC1) throw std::invalid_argument("tracker needs an 8-bit single-channel image");
  MarkerDetection d;
  if (last_) {
    d = detect_in(image, *last_);
    if (d.status == DetectionStatus::kFluxDrop) {
      // Keep the window where it is: the marker is probably there, partly hidden.
      d.pixel.setConstant(std::numeric_limits<double>::quiet_NaN());
      d.covariance.setConstant(std::numeric_limits<double>::quiet_NaN());
      return d;
    }
  }
  if (!d.found()) {
    const DetectionStatus window_status = last_ ? d.status : DetectionStatus::kNotTracked;
    d = acquire(image);
    if (!d.found()) {
      if (d.status != DetectionStatus::kFluxDrop) d.status = last_ ? window_status : d.status;
      last_.reset();
      d.pixel.setConstant(std::numeric_limits<double>::quiet_NaN());
      d.covariance.setConstant(std::numeric_limits<double>::quiet_NaN());
      return d;
    }
  }
  last_ = d.pixel;
  if (options_.detector == DetectorKind::kSubpixel) {
    reference_flux_ = reference_flux_ > 0
                          ? (1 - options_.flux_reference_smoothing) * reference_flux_ + options_.flux_reference_smoothing * d.flux_dn
                          : d.flux_dn;
  }
  return d;
}

}  // namespace tiptrack::vision
