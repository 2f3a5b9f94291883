#pragma once
// ROI tracking of one marker in one camera, with either detector (thesis §3.3.4: "the relocated mask in each
// frame is the initial guess masking window for the next frame").
//
// State machine per frame:
//  - tracking: detect in the window centred on the last estimate (or the known start position given to
//    start()); on success re-centre the window on the new estimate;
//  - lost (no estimate, or the last detection failed): full-frame search. Sub-pixel: the blobs of
//    SubpixelDetector::find_blobs, of which the one of flux rank `acquisition_rank` is taken (tip = 0, the
//    brightest; the default pen's shaft marker = 1), then a window detection there. Thesis: the pipeline on
//    the whole frame, then a window detection at its estimate.
//  - flux gate (sub-pixel): once tracked, a detection whose flux falls below flux_drop_fraction of the running
//    reference (EMA of the accepted fluxes) is reported kFluxDrop (partial occlusion biases a centroid), and
//    the reference is not updated.
// A reported failure is honest: the estimate is NaN and the status names the reason.
#include "tiptrack/vision/detect_subpixel.hpp"
#include "tiptrack/vision/detect_thesis.hpp"

#include <optional>

namespace tiptrack::vision {

enum class DetectorKind { kSubpixel, kThesis };

struct TrackerOptions {
  DetectorKind detector = DetectorKind::kSubpixel;
  int window_px = 21;               ///< square tracking window (odd)
  int acquisition_rank = 0;         ///< sub-pixel full-frame search: flux rank of the marker to take
  double flux_drop_fraction = 0.6;
  double flux_reference_smoothing = 0.2;  ///< EMA gain of the reference flux
  SubpixelDetectorOptions subpixel;
  ThesisDetectorOptions thesis;
  void validate() const;
};

class MarkerTracker {
 public:
  explicit MarkerTracker(const TrackerOptions& options = {});
  const TrackerOptions& options() const { return options_; }

  /// Known start position (thesis: "the initial position of the tool tip in the first frame is known").
  void start(const Vec2& pixel);
  /// Forget the state: the next frame makes a full-frame search.
  void reset();
  bool tracking() const { return last_.has_value(); }

  MarkerDetection track(const cv::Mat& image);

 private:
  MarkerDetection detect_in(const cv::Mat& image, const Vec2& centre);
  MarkerDetection acquire(const cv::Mat& image);

  TrackerOptions options_;
  SubpixelDetector subpixel_;
  ThesisDetector thesis_;
  std::optional<Vec2> last_;
  double reference_flux_ = 0.0;
};

}  // namespace tiptrack::vision
