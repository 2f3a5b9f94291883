// ROI tracking (detect_tracker.hpp) and frame sets (detect_frame_set.hpp): steady tracking with both detectors,
// honest loss under occlusion and out of view, re-acquisition, identity by brightness, and 4 cameras × 2
// markers on the thesis rig.
#include "render_detect_fixtures.hpp"
#include "tiptrack/vision/detect_frame_set.hpp"
#include "tiptrack/vision/render_thesis_scenario.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace tiptrack::vision {
namespace {

using testing::small_intrinsics;
using testing::tip_scene;
using testing::translation;

// A tip crossing the small camera at 0.25 m/s (≈ 3.4 px a frame at 20 frames/s).
struct CrossingTip {
  CameraModel camera{small_intrinsics(false)};
  RenderScene scene = tip_scene(translation(-0.06, -0.01, 0.8), Vec3(0.25, 0.05, 0.0));
  FrameRenderer renderer;
  cv::Mat image;
  double frame_time(int k) const { return 0.05 * k; }
  const RenderTruth& render(int k) {
    return renderer.render(camera, Eigen::Isometry3d::Identity(), scene, frame_time(k), static_cast<std::uint64_t>(k), 0, image);
  }
};

TEST(MarkerTracker, TracksAMovingTipWithBothDetectors) {
  for (const DetectorKind kind : {DetectorKind::kSubpixel, DetectorKind::kThesis}) {
    CrossingTip s;
    TrackerOptions o;
    o.detector = kind;
    MarkerTracker tracker(o);
    double sum_sq = 0;
    int found = 0;
    for (int k = 0; k < 30; ++k) {
      const RenderTruth& t = s.render(k);
      if (k == 0) tracker.start(t.markers[0].pixel + Vec2(1.2, -0.8));  // known start, roughly
      const MarkerDetection d = tracker.track(s.image);
      if (!t.markers[0].in_image || t.markers[0].pixel.x() < 8 || t.markers[0].pixel.x() > 119) continue;
      ASSERT_TRUE(d.found()) << "frame " << k << ": " << to_string(d.status);
      EXPECT_EQ(d.acquired, false);
      sum_sq += (d.pixel - t.markers[0].pixel).squaredNorm();
      ++found;
    }
    ASSERT_GT(found, 20);
    // Sub-pixel ≈ 0.04 px RMS; the thesis pipeline's boundary mean ≈ 0.3–0.4 px.
    EXPECT_LT(std::sqrt(sum_sq / found), kind == DetectorKind::kSubpixel ? 0.08 : 0.8);
  }
}

// Near the finger's edge (within half a window) the sub-pixel detector reports kClutter rather than a centroid
// pushed away by the dark edge, so it re-acquires a few frames after the tip emerges; what it reports as found
// is accurate throughout.
TEST(MarkerTracker, OcclusionIsReportedAsNotFoundAndTheTipIsReacquired) {
  for (const DetectorKind kind : {DetectorKind::kSubpixel, DetectorKind::kThesis}) {
    const bool subpixel = kind == DetectorKind::kSubpixel;
    CrossingTip s;
    TrackerOptions o;
    o.detector = kind;
    MarkerTracker tracker(o);
    // A finger (darker than the background) over the middle of the path (frames ≈ 10–14).
    const Vec2 mid = s.camera.project(s.scene.T_world_tool(0.6).translation());
    s.scene.occluders.push_back(ImageOccluder{{Vec2(mid.x() - 9, 0), Vec2(mid.x() + 9, 0), Vec2(mid.x() + 9, 96),
                                               Vec2(mid.x() - 9, 96)}, 12.0});
    int hidden_frames = 0, reacquired_at = -1;
    bool was_hidden = false;
    for (int k = 0; k < 30; ++k) {
      const RenderTruth& t = s.render(k);
      const MarkerDetection d = tracker.track(s.image);
      if (t.markers[0].visible_fraction < 0.01) {
        ++hidden_frames;
        was_hidden = true;
        EXPECT_FALSE(d.found()) << "frame " << k;
        EXPECT_TRUE(std::isnan(d.pixel.x()));
        EXPECT_NE(d.status, DetectionStatus::kFound);
      } else if (was_hidden && d.found() && reacquired_at < 0) {
        reacquired_at = k;
        EXPECT_TRUE(d.acquired) << "frame " << k;
      }
      if (d.found()) {
        EXPECT_GT(t.markers[0].visible_fraction, 0.9) << "frame " << k;
        EXPECT_LT((d.pixel - t.markers[0].pixel).norm(), subpixel ? 0.15 : 1.0) << "frame " << k;
      }
    }
    EXPECT_GE(hidden_frames, 3);
    EXPECT_GT(reacquired_at, 0) << "never re-acquired (" << (subpixel ? "sub-pixel" : "thesis") << ")";
    EXPECT_LT(reacquired_at, 20);
  }
}

TEST(MarkerTracker, PartlyHiddenTipFailsTheFluxGate) {
  CrossingTip s;
  s.scene = tip_scene(translation(0.0, 0.0, 0.8));
  MarkerTracker tracker;
  for (int k = 0; k < 3; ++k) {
    s.render(k);
    ASSERT_TRUE(tracker.track(s.image).found());
  }
  // A third of the disc hidden by something as dark as the background (no edge for kClutter to see): the
  // blob stays symmetric (it is no larger than the PSF) and moves by ≈ 0.3 px; its flux drops to ≈ 0.7.
  const Vec2 at = s.camera.project(Vec3(0.0, 0.0, 0.8));
  s.scene.occluders.push_back(ImageOccluder{{Vec2(at.x() - 8, at.y() - 8), Vec2(at.x() - 0.4, at.y() - 8),
                                             Vec2(at.x() - 0.4, at.y() + 8), Vec2(at.x() - 8, at.y() + 8)}, 20.0});
  const RenderTruth& t = s.render(3);
  ASSERT_LT(t.markers[0].visible_fraction, 0.75);
  const MarkerDetection d = tracker.track(s.image);
  EXPECT_EQ(d.status, DetectionStatus::kFluxDrop);
  EXPECT_TRUE(std::isnan(d.pixel.x()));
}

TEST(MarkerTracker, MarkerLeavingTheImageIsLostAndFoundAgainWhenItReturns) {
  CrossingTip s;
  s.scene = tip_scene(translation(0.0, 0.0, 0.8), Vec3(0.0, 0.0, 0.0));
  // Out to the right and back: x(t) = 0.3·sin(2π·0.25·t) m leaves the 128 px image (|x| > 0.23 m) mid-swing;
  // at most 0.47 m/s, a 2 px streak.
  s.scene.T_world_tool = [](double t) { return translation(0.3 * std::sin(0.5 * M_PI * t), 0.0, 0.8); };
  MarkerTracker tracker;
  int lost = 0, back = 0;
  for (int k = 0; k < 42; ++k) {
    const RenderTruth& t = s.render(k);
    const MarkerDetection d = tracker.track(s.image);
    if (!t.markers[0].in_image) {
      ++lost;
      EXPECT_FALSE(d.found());
      EXPECT_FALSE(tracker.tracking());
    } else if (lost > 0 && t.markers[0].pixel.x() > 8 && t.markers[0].pixel.x() < 119 && d.found()) {
      ++back;
      EXPECT_LT((d.pixel - t.markers[0].pixel).norm(), 0.15);
    }
  }
  EXPECT_GT(lost, 3);
  EXPECT_GT(back, 3);
}

TEST(MarkerTracker, BrightnessIdentityKeepsTheTipOffTheShaftMarker) {
  // The tip is hidden for good; only the dimmer shaft marker (≈ 0.23 of the tip's flux) stays in view.
  CrossingTip s;
  s.scene.tool = ToolModel::ir_pen();
  s.scene.T_world_tool = constant_twist_motion(translation(0.0, 0.02, 0.8) * Eigen::Isometry3d(Eigen::AngleAxisd(M_PI / 2, Vec3::UnitX())),
                                               0.0, Vec3::Zero(), Vec3::Zero());
  MarkerTracker tracker;
  const RenderTruth& t0 = s.render(0);
  ASSERT_TRUE(t0.markers[0].in_image && t0.markers[1].in_image);
  ASSERT_TRUE(tracker.track(s.image).found());
  const Vec2 tip = t0.markers[0].pixel;
  s.scene.occluders.push_back(ImageOccluder{{Vec2(tip.x() - 5, tip.y() - 5), Vec2(tip.x() + 5, tip.y() - 5),
                                             Vec2(tip.x() + 5, tip.y() + 5), Vec2(tip.x() - 5, tip.y() + 5)}, 20.0});
  for (int k = 1; k < 8; ++k) {
    s.render(k);
    const MarkerDetection d = tracker.track(s.image);
    EXPECT_FALSE(d.found()) << "frame " << k << " took the shaft marker for the tip";
  }
}

TEST(FrameSetTracker, FourCamerasTwoMarkersOnTheThesisRig) {
  DetectionScenarioOptions so;
  so.render.noise_outside_rois = false;  // noise in the marker boxes grown by 12 px: the windows see it all
  const DetectionScenario s = make_thesis_detection_scenario(so);
  FrameRenderer renderer(s.render);
  FrameSetTracker tracker(s.rig.size(), ranked_marker_options(DetectorKind::kSubpixel, s.scene.tool.markers.size()));
  ASSERT_EQ(tracker.camera_count(), 4u);
  ASSERT_EQ(tracker.marker_count(), 2u);
  std::vector<cv::Mat> images(4);
  std::vector<RenderTruth> truths(4);
  int found[2] = {0, 0}, eligible[2] = {0, 0};
  double sum_sq[2] = {0, 0};
  for (int f = 0; f < 40; ++f) {
    for (std::size_t c = 0; c < 4; ++c)
      truths[c] = renderer.render(s.rig.camera(c).model, s.rig.camera(c).T_world_cam, s.scene, s.frame_time(f), f, static_cast<int>(c), images[c]);
    const auto& results = tracker.track(images);
    ASSERT_EQ(results.size(), 4u);
    for (std::size_t c = 0; c < 4; ++c) {
      for (std::size_t m = 0; m < 2; ++m) {
        const MarkerTruth& t = truths[c].markers[m];
        const MarkerDetection& d = results[c][m];
        if (d.found()) {
          ++found[m];
          sum_sq[m] += (d.pixel - t.pixel).squaredNorm();
          EXPECT_LT((d.pixel - t.pixel).norm(), 0.6) << "camera " << c << " marker " << m << " frame " << f;
        } else {
          EXPECT_TRUE(std::isnan(d.pixel.x()));
        }
        eligible[m] += t.in_image && t.visible_fraction > 0.999 ? 1 : 0;
      }
    }
  }
  for (int m = 0; m < 2; ++m) {
    EXPECT_GT(found[m], 0.85 * eligible[m]) << "marker " << m;
    EXPECT_LT(std::sqrt(sum_sq[m] / found[m]), m == 0 ? 0.08 : 0.25) << "marker " << m;
  }
  EXPECT_THROW(tracker.track(std::vector<cv::Mat>(3)), std::invalid_argument);
  EXPECT_THROW(tracker.start(4, 0, Vec2(1, 1)), std::out_of_range);
}

namespace {

struct MarkerCounts {
  int found[2] = {0, 0};
  int eligible[2] = {0, 0};
  double worst_px[2] = {0, 0};
};

// Frames f0 … f1 − 1 of a scenario through a frame-set tracker; counts per marker over every camera.
MarkerCounts track_frames(const DetectionScenario& s, FrameSetTracker& tracker, int f0, int f1) {
  FrameRenderer renderer(s.render);
  std::vector<cv::Mat> images(s.rig.size());
  std::vector<RenderTruth> truths(s.rig.size());
  MarkerCounts counts;
  for (int f = f0; f < f1; ++f) {
    for (std::size_t c = 0; c < s.rig.size(); ++c)
      truths[c] = renderer.render(s.rig.camera(c).model, s.rig.camera(c).T_world_cam, s.scene, s.frame_time(f), f,
                                  static_cast<int>(c), images[c]);
    const auto& results = tracker.track(images);
    for (std::size_t c = 0; c < s.rig.size(); ++c) {
      for (std::size_t m = 0; m < 2; ++m) {
        const MarkerTruth& t = truths[c].markers[m];
        const MarkerDetection& d = results[c][m];
        const bool eligible = t.in_image && t.visible_fraction > 0.999 &&
                              (truths[c].markers[0].pixel - truths[c].markers[1].pixel).norm() > 8.0;
        if (!eligible) continue;
        ++counts.eligible[m];
        if (!d.found()) continue;
        ++counts.found[m];
        counts.worst_px[m] = std::max(counts.worst_px[m], (d.pixel - t.pixel).norm());
      }
    }
  }
  return counts;
}

}  // namespace

// At 5 frames/s on hand-3d the tip moves 10 px (median) to 25 px (p99) between frames in a thesis-rig
// camera, more than the 21 px window's half-width, and the window often holds the other marker. Measured
// before the immediate search of detect_tracker.hpp: 70 % of the tips found; after: 95 %. Markers closer
// than 8 px (blends) are not counted.
TEST(FrameSetTracker, KeepsBothMarkersAtFiveFramesPerSecond) {
  DetectionScenarioOptions so;
  so.frame_rate_hz = 5.0;
  const DetectionScenario s = make_thesis_detection_scenario(so);
  FrameSetTracker tracker(s.rig.size(), ranked_marker_options(DetectorKind::kSubpixel, 2),
                          FrameSetOptions::for_frame_rate(so.frame_rate_hz));
  FrameRenderer renderer(s.render);
  for (std::size_t c = 0; c < s.rig.size(); ++c) {
    cv::Mat image;
    const RenderTruth& t = renderer.render(s.rig.camera(c).model, s.rig.camera(c).T_world_cam, s.scene,
                                           s.frame_time(0), 0, static_cast<int>(c), image);
    for (std::size_t m = 0; m < 2; ++m) tracker.start(c, m, t.markers[m].pixel);
  }
  const MarkerCounts counts = track_frames(s, tracker, 0, 100);
  for (int m = 0; m < 2; ++m) {
    EXPECT_GT(counts.found[m], 0.9 * counts.eligible[m]) << "marker " << m;
    EXPECT_LT(counts.worst_px[m], 0.6) << "marker " << m;
  }
  EXPECT_EQ(FrameSetOptions::for_frame_rate(20.0).seen_memory_frames, 3);
  EXPECT_EQ(FrameSetOptions::for_frame_rate(5.0).seen_memory_frames, 0);
  EXPECT_THROW(FrameSetOptions::for_frame_rate(0.0), std::invalid_argument);
}

// Both trackers of every camera started on the tip (as when the first frame shows the two markers merged):
// the shaft marker's tracker must leave the tip's blob and find its own, instead of the two following one
// blob (each reported blended) for the rest of the run.
TEST(FrameSetTracker, TwoTrackersOnOneBlobSeparate) {
  const DetectionScenario s = make_thesis_detection_scenario({});
  FrameSetTracker tracker(s.rig.size(), ranked_marker_options(DetectorKind::kSubpixel, 2));
  FrameRenderer renderer(s.render);
  for (std::size_t c = 0; c < s.rig.size(); ++c) {
    cv::Mat image;
    const RenderTruth& t = renderer.render(s.rig.camera(c).model, s.rig.camera(c).T_world_cam, s.scene,
                                           s.frame_time(0), 0, static_cast<int>(c), image);
    for (std::size_t m = 0; m < 2; ++m) tracker.start(c, m, t.markers[0].pixel);
  }
  track_frames(s, tracker, 0, 5);
  const MarkerCounts counts = track_frames(s, tracker, 5, 40);
  for (int m = 0; m < 2; ++m) {
    EXPECT_GT(counts.found[m], 0.85 * counts.eligible[m]) << "marker " << m;
    EXPECT_LT(counts.worst_px[m], 0.6) << "marker " << m;
  }
}

TEST(TrackerOptions, AreValidatedNamingTheField) {
  TrackerOptions o;
  o.window_px = 20;
  try {
    MarkerTracker t(o);
    FAIL() << "even window accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("window_px"), std::string::npos);
  }
  o = TrackerOptions{};
  o.identity_ratio = 0;
  EXPECT_THROW(MarkerTracker{o}, std::invalid_argument);
  EXPECT_THROW(FrameSetTracker(0, {TrackerOptions{}}), std::invalid_argument);
}

}  // namespace
}  // namespace tiptrack::vision
