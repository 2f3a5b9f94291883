#pragma once
// Detection on a whole frame set: N cameras × M markers, one call with N images → N rows of M results.
// Each (camera, marker) pair has its own MarkerTracker; marker m uses the tracker options of entry m (e.g. the
// tip with acquisition_rank 0, the shaft marker with rank 1).
//
// Per camera, the markers that are being tracked run first (window detections), then the lost ones search the
// frame with the positions found so far claimed (detect_tracker.hpp), so that two markers never take the same
// blob. Finally, a found marker is reported kBlended (estimate NaN) if another marker of the same camera is
// within its aperture (MarkerDetection::aperture_px) plus blend_margin_px (the reach of the other blob's light):
// its centroid then includes light of the other. The other marker's position is its estimate in this frame,
// found or not (a window detection rejected by a flux gate still has one), else where its tracker last saw it,
// if that is at most seen_memory_frames frames ago: a marker lost while merged with another is still nearby.
// The trackers keep their state, so tracking resumes when the images separate. Without this rule a blob that
// merges slowly with another one (the shaft marker passing in front of the tip when the pen points at a
// camera) passes every flux gate and biases the tip by up to ≈ 1 px.
#include "tiptrack/vision/detect_tracker.hpp"

#include <vector>

namespace tiptrack::vision {

/// Tracker options for markers given in decreasing flux order (as ToolModel::ir_pen: tip, shaft): marker m is
/// first acquired as the m-th brightest blob.
std::vector<TrackerOptions> ranked_marker_options(DetectorKind detector, std::size_t marker_count,
                                                  const TrackerOptions& base = {});

struct FrameSetOptions {
  double blend_margin_px = 3.0;
  int seen_memory_frames = 3;  ///< 0.15 s at 20 frames/s (the design rate); for_frame_rate() scales it
  /// Throws std::invalid_argument naming the bad field.
  void validate() const;
  /// The defaults with the seen-memory held at 0.15 s of frames at this rate: a position seen 0.6 s ago (3
  /// frames at 5 frames/s) is ~10 px off on a hand-held tool and would declare blends that are not there.
  static FrameSetOptions for_frame_rate(double frames_per_second);
};

class FrameSetTracker {
 public:
  FrameSetTracker(std::size_t camera_count, const std::vector<TrackerOptions>& marker_options,
                  const FrameSetOptions& options = {});

  std::size_t camera_count() const { return camera_count_; }
  std::size_t marker_count() const { return marker_count_; }

  /// Known start pixel of marker m in camera c (NaN → leave that tracker to search the full frame).
  /// std::out_of_range for a bad index.
  void start(std::size_t camera, std::size_t marker, const Vec2& pixel);
  void reset();

  /// images.size() must equal camera_count() (std::invalid_argument otherwise). results[c][m].
  const std::vector<std::vector<MarkerDetection>>& track(const std::vector<cv::Mat>& images);

 private:
  std::size_t camera_count_, marker_count_;
  FrameSetOptions options_;
  std::vector<MarkerTracker> trackers_;  ///< camera-major
  std::vector<std::vector<MarkerDetection>> results_;
  std::vector<Vec2> claimed_;
  std::vector<Vec2> positions_;  ///< per marker of the current camera, NaN if unknown
  std::vector<unsigned char> blended_;
};

}  // namespace tiptrack::vision
