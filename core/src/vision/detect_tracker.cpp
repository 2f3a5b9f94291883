// ROI tracker for one marker in one camera (detect_tracker.hpp).
#include "tiptrack/vision/detect_tracker.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>

namespace tiptrack::vision {

namespace {

constexpr std::size_t kMaxSearchCandidates = 8;

void mark_not_found(MarkerDetection* d) {
  d->pixel.setConstant(std::numeric_limits<double>::quiet_NaN());
  d->covariance.setConstant(std::numeric_limits<double>::quiet_NaN());
}

bool gated_status(DetectionStatus s) {
  return s == DetectionStatus::kFluxDrop || s == DetectionStatus::kFluxJump || s == DetectionStatus::kBlended ||
         s == DetectionStatus::kAsymmetric || s == DetectionStatus::kClutter;
}

}  // namespace

void TrackerOptions::validate() const {
  if (window_px < 7 || window_px % 2 == 0) throw std::invalid_argument("tracker window_px must be odd and >= 7");
  if (acquisition_rank < 0) throw std::invalid_argument("tracker acquisition_rank must be >= 0");
  if (!(flux_drop_fraction >= 0 && flux_drop_fraction < 1)) throw std::invalid_argument("tracker flux_drop_fraction must be in [0, 1)");
  if (!(peak_gate >= 0 && peak_gate < 1)) throw std::invalid_argument("tracker peak_gate must be in [0, 1)");
  if (!(identity_ratio > 0 && identity_ratio <= 1)) throw std::invalid_argument("tracker identity_ratio must be in (0, 1]");
  if (!(reference_smoothing > 0 && reference_smoothing <= 1)) throw std::invalid_argument("tracker reference_smoothing must be in (0, 1]");
  if (!(identity_smoothing > 0 && identity_smoothing <= 1)) throw std::invalid_argument("tracker identity_smoothing must be in (0, 1]");
  if (!(claim_radius_px >= 0)) throw std::invalid_argument("tracker claim_radius_px must be >= 0");
  if (max_gated_frames < 0) throw std::invalid_argument("tracker max_gated_frames must be >= 0");
  if (!(recentre_px >= 0)) throw std::invalid_argument("tracker recentre_px must be >= 0");
  subpixel.validate();
  thesis.validate();
}

MarkerTracker::MarkerTracker(const TrackerOptions& options)
    : options_(options), subpixel_(options.subpixel), thesis_(options.thesis) {
  options_.validate();
  candidates_.reserve(kMaxSearchCandidates);
}

void MarkerTracker::start(const Vec2& pixel) {
  if (pixel.allFinite()) last_ = pixel; else last_.reset();
}

void MarkerTracker::reset() {
  last_.reset();
  last_seen_.reset();
  frames_since_seen_ = 0;
  gated_frames_ = 0;
  reference_ = 0.0;
  identity_ = 0.0;
  previous_reference_ = 0.0;
  previous_identity_ = 0.0;
}

double MarkerTracker::brightness(const MarkerDetection& d) const {
  return options_.detector == DetectorKind::kSubpixel ? d.flux_dn : d.peak_dn;
}

void MarkerTracker::seen(const Vec2& pixel) {
  if (!pixel.allFinite()) return;
  last_seen_ = pixel;
  frames_since_seen_ = 0;
}

MarkerDetection MarkerTracker::detect_in(const cv::Mat& image, const Vec2& centre) {
  const cv::Rect window = centred_window(centre, cv::Size(options_.window_px, options_.window_px), image.size());
  return options_.detector == DetectorKind::kSubpixel ? subpixel_.detect(image, window) : thesis_.detect(image, window);
}

void MarkerTracker::apply_gate(MarkerDetection* d) const {
  if (!d->found() || !(reference_ > 0)) return;
  const double gate = options_.detector == DetectorKind::kSubpixel ? options_.flux_drop_fraction : options_.peak_gate;
  const double b = brightness(*d);
  const double k = options_.identity_ratio;
  if (b < gate * reference_ || b < k * identity_) d->status = DetectionStatus::kFluxDrop;
  else if (b * gate > reference_ || b * k > identity_) d->status = DetectionStatus::kFluxJump;
}

bool MarkerTracker::is_claimed(const Vec2& pixel, const std::vector<Vec2>& claimed) const {
  if (!pixel.allFinite()) return false;
  const double claim_sq = options_.claim_radius_px * options_.claim_radius_px;
  for (const Vec2& c : claimed)
    if (c.allFinite() && (pixel - c).squaredNorm() <= claim_sq) return true;
  return false;
}

void MarkerTracker::discard_brightness() {
  reference_ = previous_reference_;
  identity_ = previous_identity_;
}

bool MarkerTracker::another_marker(const MarkerDetection& d) const {
  if (!(identity_ > 0) || !d.pixel.allFinite() || !(brightness(d) > 0)) return false;
  return std::abs(std::log(brightness(d) / identity_)) > -std::log(options_.identity_ratio);
}

MarkerDetection MarkerTracker::acquire(const cv::Mat& image, const std::vector<Vec2>& claimed) {
  const std::vector<BlobCandidate>& blobs = subpixel_.find_blobs(image);
  candidates_.clear();
  for (const BlobCandidate& b : blobs) {
    if (!is_claimed(b.centroid, claimed) && candidates_.size() < kMaxSearchCandidates) candidates_.push_back(&b);
  }
  MarkerDetection chosen;
  chosen.status = DetectionStatus::kNotTracked;
  if (reference_ > 0) {
    // Re-acquisition: the candidate most like the tracked marker.
    double best = -std::log(options_.identity_ratio);
    for (const BlobCandidate* b : candidates_) {
      MarkerDetection d = detect_in(image, b->centroid);
      if (!d.found()) continue;
      const double distance = std::abs(std::log(brightness(d) / identity_));
      if (distance <= best) {
        best = distance;
        chosen = d;
      }
    }
  } else if (static_cast<std::size_t>(options_.acquisition_rank) < blobs.size()) {
    // First acquisition: rank among all blobs; a claimed one is not taken.
    const BlobCandidate* ranked = &blobs[static_cast<std::size_t>(options_.acquisition_rank)];
    for (const BlobCandidate* b : candidates_)
      if (b == ranked) chosen = detect_in(image, b->centroid);
  }
  apply_gate(&chosen);
  chosen.acquired = true;
  return chosen;
}

MarkerDetection MarkerTracker::track(const cv::Mat& image, const std::vector<Vec2>& claimed) {
  if (image.type() != CV_8UC1) throw std::invalid_argument("tracker needs an 8-bit single-channel image");
  ++frames_since_seen_;
  MarkerDetection d;
  DetectionStatus window_status = DetectionStatus::kNotTracked;
  if (last_) {
    d = detect_in(image, *last_);
    // Sub-pixel detector: re-centre once on the estimate when the marker has moved off the window's centre:
    // the window cut the blob (a streak at hand speeds), and the aperture that the detector sizes from the
    // blob's core inside the window came out too small, which biases the centroid by tenths of a pixel. (The
    // thesis pipeline takes the largest boundary in its window; it is left as the thesis runs it.)
    if (options_.detector == DetectorKind::kSubpixel && d.pixel.allFinite() &&
        (d.pixel - *last_).norm() > options_.recentre_px) {
      d = detect_in(image, d.pixel);
    }
    apply_gate(&d);
    // The window holds a blob that is not this marker's: its brightness is another marker's (at a low frame
    // rate the window, placed where the marker was a frame ago, can catch another one), or another marker of
    // this camera has already taken it (two trackers on one merged blob would otherwise follow it together
    // for ever once the images separate). Search this frame now, claimed blobs excluded, instead of following
    // it. A taken blob still counts as where this marker was seen (it is probably merged into it), so that
    // the other marker is reported blended (detect_frame_set.hpp).
    const bool taken = is_claimed(d.pixel, claimed);
    const bool other = taken || another_marker(d);
    if (!other || taken) seen(d.pixel);
    const bool gated = gated_status(d.status) && !other;
    if (gated && ++gated_frames_ <= options_.max_gated_frames) {
      // The marker is probably there, partly hidden or merged with another blob: the window follows the raw
      // estimate, the result is reported not found.
      if (d.pixel.allFinite()) last_ = d.pixel;
      mark_not_found(&d);
      return d;
    }
    if (!gated) gated_frames_ = 0;
    window_status = d.status;
    if (other) d.status = DetectionStatus::kNotTracked;
  }
  if (!d.found()) {
    d = acquire(image, claimed);
    seen(d.pixel);
    if (!d.found()) {
      // The window's reason if the marker was tracked; else the search's.
      if (last_ && d.status == DetectionStatus::kNotTracked) d.status = window_status;
      last_.reset();
      gated_frames_ = 0;
      mark_not_found(&d);
      return d;
    }
  }
  gated_frames_ = 0;
  last_ = d.pixel;
  previous_reference_ = reference_;
  previous_identity_ = identity_;
  const double b = brightness(d);
  reference_ = reference_ > 0 ? (1 - options_.reference_smoothing) * reference_ + options_.reference_smoothing * b : b;
  identity_ = identity_ > 0 ? (1 - options_.identity_smoothing) * identity_ + options_.identity_smoothing * b : b;
  return d;
}

}  // namespace tiptrack::vision
