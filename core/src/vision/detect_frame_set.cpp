// Detection on a frame set from N cameras (detect_frame_set.hpp).
#include "tiptrack/vision/detect_frame_set.hpp"

#include <stdexcept>
#include <string>

namespace tiptrack::vision {

FrameSetTracker::FrameSetTracker(std::size_t camera_count, const std::vector<TrackerOptions>& marker_options)
    : camera_count_(camera_count), marker_count_(marker_options.size()) {
  if (camera_count == 0) throw std::invalid_argument("frame set needs at least one camera");
  if (marker_options.empty()) throw std::invalid_argument("frame set needs at least one marker");
  trackers_.reserve(camera_count * marker_count_);
  for (std::size_t c = 0; c < camera_count; ++c)
    for (const TrackerOptions& o : marker_options) trackers_.emplace_back(o);
  results_.assign(camera_count, std::vector<MarkerDetection>(marker_count_));
}

void FrameSetTracker::start(std::size_t camera, std::size_t marker, const Vec2& pixel) {
  if (camera >= camera_count_ || marker >= marker_count_) throw std::out_of_range("frame set start: bad camera or marker index");
  trackers_[camera * marker_count_ + marker].start(pixel);
}

void FrameSetTracker::reset() {
  for (MarkerTracker& t : trackers_) t.reset();
}

const std::vector<std::vector<MarkerDetection>>& FrameSetTracker::track(const std::vector<cv::Mat>& images) {
  if (images.size() != camera_count_)
    throw std::invalid_argument("frame set has " + std::to_string(images.size()) + " images for " +
                                std::to_string(camera_count_) + " cameras");
  for (std::size_t c = 0; c < camera_count_; ++c)
    for (std::size_t m = 0; m < marker_count_; ++m) results_[c][m] = trackers_[c * marker_count_ + m].track(images[c]);
  return results_;
}

}  // namespace tiptrack::vision
