// Detection on a frame set from N cameras (detect_frame_set.hpp).
#include "tiptrack/vision/detect_frame_set.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace tiptrack::vision {

std::vector<TrackerOptions> ranked_marker_options(DetectorKind detector, std::size_t marker_count,
                                                  const TrackerOptions& base) {
  std::vector<TrackerOptions> options(marker_count, base);
  for (std::size_t m = 0; m < marker_count; ++m) {
    options[m].detector = detector;
    options[m].acquisition_rank = static_cast<int>(m);
  }
  return options;
}

void FrameSetOptions::validate() const {
  if (!(blend_margin_px >= 0)) throw std::invalid_argument("frame set blend_margin_px must be >= 0");
  if (seen_memory_frames < 0) throw std::invalid_argument("frame set seen_memory_frames must be >= 0");
}

FrameSetOptions FrameSetOptions::for_frame_rate(double frames_per_second) {
  if (!(frames_per_second > 0)) throw std::invalid_argument("frame set frame rate must be > 0");
  constexpr double kSeenMemoryS = 0.15;
  FrameSetOptions options;
  options.seen_memory_frames = static_cast<int>(std::floor(kSeenMemoryS * frames_per_second + 1e-9));
  return options;
}

FrameSetTracker::FrameSetTracker(std::size_t camera_count, const std::vector<TrackerOptions>& marker_options,
                                 const FrameSetOptions& options)
    : camera_count_(camera_count), marker_count_(marker_options.size()), options_(options) {
  options_.validate();
  if (camera_count == 0) throw std::invalid_argument("frame set camera_count must be >= 1");
  if (marker_options.empty()) throw std::invalid_argument("frame set needs at least one marker's tracker options");
  trackers_.reserve(camera_count * marker_count_);
  for (std::size_t c = 0; c < camera_count; ++c)
    for (const TrackerOptions& o : marker_options) trackers_.emplace_back(o);
  results_.assign(camera_count, std::vector<MarkerDetection>(marker_count_));
  claimed_.reserve(marker_count_);
  positions_.resize(marker_count_);
  blended_.resize(marker_count_);
}

void FrameSetTracker::start(std::size_t camera, std::size_t marker, const Vec2& pixel) {
  if (camera >= camera_count_) throw std::out_of_range("frame set start: camera " + std::to_string(camera) + " out of range");
  if (marker >= marker_count_) throw std::out_of_range("frame set start: marker " + std::to_string(marker) + " out of range");
  trackers_[camera * marker_count_ + marker].start(pixel);
}

void FrameSetTracker::reset() {
  for (MarkerTracker& t : trackers_) t.reset();
}

const std::vector<std::vector<MarkerDetection>>& FrameSetTracker::track(const std::vector<cv::Mat>& images) {
  if (images.size() != camera_count_)
    throw std::invalid_argument("frame set has " + std::to_string(images.size()) + " images for " +
                                std::to_string(camera_count_) + " cameras");
  for (std::size_t c = 0; c < camera_count_; ++c) {
    MarkerTracker* row = &trackers_[c * marker_count_];
    std::vector<MarkerDetection>& out = results_[c];
    claimed_.clear();
    // Tracked markers first (pass 0), then the lost ones search with the found positions claimed (pass 1).
    for (int pass = 0; pass < 2; ++pass) {
      for (std::size_t m = 0; m < marker_count_; ++m) {
        if (row[m].tracking() != (pass == 0)) continue;
        out[m] = row[m].track(images[c], claimed_);
        if (out[m].found()) claimed_.push_back(out[m].pixel);
      }
    }
    // Blends: another marker's position within this one's aperture plus the reach of its light.
    for (std::size_t m = 0; m < marker_count_; ++m) {
      const MarkerTracker& t = row[m];
      const bool recent = t.last_seen() && t.frames_since_seen() <= options_.seen_memory_frames;
      positions_[m] = out[m].found() ? out[m].pixel : recent ? *t.last_seen() : Vec2::Constant(std::numeric_limits<double>::quiet_NaN());
    }
    for (std::size_t m = 0; m < marker_count_; ++m) {
      blended_[m] = 0;
      if (!out[m].found()) continue;
      const double reach = out[m].aperture_px + options_.blend_margin_px;
      for (std::size_t n = 0; n < marker_count_; ++n)
        if (n != m && positions_[n].allFinite() && (positions_[n] - out[m].pixel).squaredNorm() < reach * reach) blended_[m] = 1;
    }
    for (std::size_t m = 0; m < marker_count_; ++m) {
      if (!blended_[m]) continue;
      row[m].discard_brightness();
      out[m].status = DetectionStatus::kBlended;
      out[m].pixel.setConstant(std::numeric_limits<double>::quiet_NaN());
      out[m].covariance.setConstant(std::numeric_limits<double>::quiet_NaN());
    }
  }
  return results_;
}

}  // namespace tiptrack::vision
