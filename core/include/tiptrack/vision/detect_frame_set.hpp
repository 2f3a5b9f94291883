#pragma once
// Detection on a whole frame set: N cameras × M markers, one call with N images → N rows of M results.
// Each (camera, marker) pair has its own MarkerTracker; marker m uses the tracker options of entry m (e.g. the
// tip with acquisition_rank 0, the shaft marker with rank 1).
#include "tiptrack/vision/detect_tracker.hpp"

#include <vector>

namespace tiptrack::vision {

class FrameSetTracker {
 public:
  FrameSetTracker(std::size_t camera_count, const std::vector<TrackerOptions>& marker_options);

  std::size_t camera_count() const { return camera_count_; }
  std::size_t marker_count() const { return marker_count_; }

  /// Known start pixel of marker m in camera c (NaN → leave that tracker to search the full frame).
  void start(std::size_t camera, std::size_t marker, const Vec2& pixel);
  void reset();

  /// images.size() must equal camera_count() (std::invalid_argument otherwise). results[c][m].
  const std::vector<std::vector<MarkerDetection>>& track(const std::vector<cv::Mat>& images);

 private:
  std::size_t camera_count_, marker_count_;
  std::vector<MarkerTracker> trackers_;  ///< camera-major
  std::vector<std::vector<MarkerDetection>> results_;
};

}  // namespace tiptrack::vision
