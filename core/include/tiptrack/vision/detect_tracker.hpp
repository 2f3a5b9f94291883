#pragma once
// ROI tracking of one marker in one camera, with either detector (thesis §3.3.4: "the relocated mask in each
// frame is the initial guess masking window for the next frame").
//
// Brightness of a detection: its flux (sub-pixel) or its peak height (thesis, 3×3 mean above the window
// median). Two EMAs of the accepted ones serve as references: a fast one (gain reference_smoothing) for the
// frame-to-frame gate and a slow one (gain identity_smoothing, ≈ 1 s at 20 frames/s) that identifies the
// marker: the default pen's shaft marker has ≈ 0.23 of the tip's flux (render_scene.hpp), and a marker that is
// hidden or merged gradually drags the fast reference along but not the slow one.
//
// State machine per frame:
//  - tracking: detect in the window centred on the last estimate (or the known start position given to
//    start()); sub-pixel: if the estimate lies more than recentre_px from the window's centre, detect once more in a
//    window centred on it (the first window cut the blob, and the aperture sized from that cut core is too
//    small: a 4 px streak measured through a 3 px aperture was 0.18 px off); on success re-centre the window
//    on the new estimate.
//  - brightness gate (once a reference exists): a window detection below gate·fast reference or below
//    identity_ratio·slow reference is reported kFluxDrop (a partly hidden marker biases the centroid), one
//    above fast/gate or slow/identity_ratio kFluxJump (another blob merged into it); gate =
//    flux_drop_fraction (sub-pixel) or peak_gate (thesis; the peak of a blob also falls with motion blur and
//    with its sub-pixel phase, so its gate is looser). The references are not updated. The fast gain 0.5
//    follows the 1/Z² change of the flux: at 20 frames/s a tip approaching a camera at 0.84 m at 0.5 m/s
//    gains 6 % a frame, and the EMA lags such a ramp by (1 − gain)/gain of a step, 6 %; the slow one lags
//    the ±25 % flux swings of a ±10 cm depth excursion by less than its ×2 gate.
//  - another marker's blob in the window: its brightness is outside [identity_ratio, 1/identity_ratio] of the
//    slow reference, or another marker of this camera found it already (`claimed`). The frame is searched at
//    once (below), claimed blobs excluded, instead of holding the window on it: at 5 frames/s the window,
//    placed where the marker was 0.2 s ago, often holds the other marker, and two trackers that started on
//    one merged blob would otherwise follow it together after the images separate.
//  - blend (detect_subpixel.hpp step 6, detect_thesis.hpp): reported not found.
//  - after a gate or blend failure the window follows the raw estimate (the marker is probably there) for up
//    to max_gated_frames consecutive frames; then the marker counts as lost.
//  - lost (no estimate, or the window detection failed otherwise): full-frame search. The candidates are the
//    blobs of SubpixelDetector::find_blobs for both detectors (the thesis assumes a known start and has no
//    search of its own; its pipeline on a whole frame finds the largest boundary, not a given marker), minus
//    those within claim_radius_px of a position `claimed` by another marker of the same camera in this frame
//    (FrameSetTracker passes them). Of the rest:
//      · with a reference: a window detection at each (brightest first, at most 8); of the found ones the one
//        whose brightness is nearest (in ratio) to the slow reference, within [identity_ratio,
//        1/identity_ratio];
//      · without (first acquisition): the blob of flux rank `acquisition_rank` among all blobs (tip = 0, the
//        brightest; the default pen's shaft marker = 1), if it is not claimed. This assumes that all ranked
//        markers are in view; start() with known positions (the thesis' assumption) avoids it.
// A reported failure is honest: the estimate and covariance are NaN and the status names the reason (the
// window detection's status when the marker was tracked, kNotTracked when a search found no candidate).
#include "tiptrack/vision/detect_subpixel.hpp"
#include "tiptrack/vision/detect_thesis.hpp"

#include <optional>
#include <vector>

namespace tiptrack::vision {

enum class DetectorKind { kSubpixel, kThesis };

struct TrackerOptions {
  DetectorKind detector = DetectorKind::kSubpixel;
  int window_px = 21;               ///< square tracking window (odd, ≥ 7)
  int acquisition_rank = 0;         ///< first acquisition: flux rank of the marker among all blobs
  double flux_drop_fraction = 0.75; ///< sub-pixel brightness gate (flux)
  double peak_gate = 0.5;           ///< thesis brightness gate (peak)
  double identity_ratio = 0.5;      ///< brightness ratio to the slow reference accepted (gate and search)
  double reference_smoothing = 0.5; ///< EMA gain of the fast reference brightness
  double identity_smoothing = 0.05; ///< EMA gain of the slow (identity) reference brightness
  double claim_radius_px = 4.0;     ///< blobs this close to a claimed position are not candidates
  int max_gated_frames = 2;         ///< consecutive gated/blended window detections before a search
  double recentre_px = 2.0;         ///< sub-pixel: estimate this far off the window centre → detect again there
  SubpixelDetectorOptions subpixel;
  ThesisDetectorOptions thesis;
  /// Throws std::invalid_argument naming the bad field.
  void validate() const;
};

class MarkerTracker {
 public:
  explicit MarkerTracker(const TrackerOptions& options = {});
  const TrackerOptions& options() const { return options_; }

  /// Known start position (thesis: "the initial position of the tool tip in the first frame is known"); a
  /// non-finite pixel leaves the tracker lost (the next frame searches).
  void start(const Vec2& pixel);
  /// Forget the state, including the reference brightness: the next frame makes a first acquisition.
  void reset();
  bool tracking() const { return last_.has_value(); }
  double reference_brightness() const { return reference_; }
  double identity_brightness() const { return identity_; }
  /// The last raw estimate (found, or rejected by a gate or as blended) and the frames since it was made (0 =
  /// this frame); nullopt before any estimate or after reset().
  const std::optional<Vec2>& last_seen() const { return last_seen_; }
  int frames_since_seen() const { return frames_since_seen_; }

  /// One frame. `claimed`: positions of other markers found in this frame (ignored by the search).
  MarkerDetection track(const cv::Mat& image, const std::vector<Vec2>& claimed = {});

  /// The brightness this tracker gates on (flux or peak, see top).
  double brightness(const MarkerDetection& d) const;

  /// Undo the last found detection's update of the reference brightnesses: FrameSetTracker calls it when it
  /// reports that detection blended (its flux includes another marker's light and must not become this
  /// marker's identity).
  void discard_brightness();

 private:
  MarkerDetection detect_in(const cv::Mat& image, const Vec2& centre);
  void apply_gate(MarkerDetection* d) const;
  /// A detection whose brightness is outside [identity_ratio, 1/identity_ratio] of the slow reference: a
  /// different marker, not this one partly hidden.
  bool another_marker(const MarkerDetection& d) const;
  bool is_claimed(const Vec2& pixel, const std::vector<Vec2>& claimed) const;
  MarkerDetection acquire(const cv::Mat& image, const std::vector<Vec2>& claimed);
  void seen(const Vec2& pixel);

  TrackerOptions options_;
  SubpixelDetector subpixel_;
  ThesisDetector thesis_;
  std::optional<Vec2> last_;
  std::optional<Vec2> last_seen_;
  int frames_since_seen_ = 0;
  double reference_ = 0.0;
  double identity_ = 0.0;
  double previous_reference_ = 0.0;
  double previous_identity_ = 0.0;
  int gated_frames_ = 0;
  std::vector<const BlobCandidate*> candidates_;
};

}  // namespace tiptrack::vision
