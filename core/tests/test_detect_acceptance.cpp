// Detection on rendered frames of the thesis rig with motion blur at hand speeds; the
// sub-pixel detector's tip error ≤ 0.1 px RMS, the thesis pipeline's figure beside it.
//
// Scenario (render_thesis_scenario.hpp): the thesis rig's 4 cameras, the default pen on hand-3d (seed 1; tip
// speed median 0.29 m/s, p95 0.50 m/s, max 0.56 m/s over these 12.5 s; in camera 1 up to 138 px/s, a 2.3 px
// streak over the 1/60 s exposure), 20 frame sets/s, default defocus and noise. Truth: the projection of the tip sphere's
// centre at mid-exposure. Error: |estimate − truth| over every found (camera, frame) pair, whatever the
// marker's visibility (a detector that reports a hidden tip as found pays for it here).
//
// Tolerance: 250 frame sets give ≈ 950 found tips; the measured RMS is 0.045 px (0.047 on 7564 found pairs of
// 2000 frame sets in tools/bench/bench_detection), and its sampling error here is ≈ 3 %. The 0.1 px limit is the acceptance's; it
// fails for a bias of ≈ 0.09 px or for ≈ 8 undetected 1 px outliers (merged markers reported as found).
// Only the marker boxes grown by 12 px get noise (noise_outside_rois = false): the 21 px tracking windows lie
// inside them, so the detections see exactly the default noise, and the test renders 10× faster.
#include "tiptrack/vision/detect_frame_set.hpp"
#include "tiptrack/vision/render_thesis_scenario.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

namespace tiptrack::vision {
namespace {

struct TipFigure {
  double sum_sq = 0;
  int found = 0, unhidden = 0, unhidden_found = 0;
  double rms() const { return std::sqrt(sum_sq / std::max(found, 1)); }
  double found_fraction() const { return static_cast<double>(unhidden_found) / std::max(unhidden, 1); }
};

TEST(DetectionAcceptance, SubpixelTipErrorOnTheThesisRigIsBelowATenthOfAPixelRms) {
  DetectionScenarioOptions so;
  so.seed = 1;
  so.render.noise_outside_rois = false;
  const DetectionScenario s = make_thesis_detection_scenario(so);
  FrameRenderer renderer(s.render);
  const std::size_t markers = s.scene.tool.markers.size();
  FrameSetTracker subpixel(s.rig.size(), ranked_marker_options(DetectorKind::kSubpixel, markers));
  FrameSetTracker thesis(s.rig.size(), ranked_marker_options(DetectorKind::kThesis, markers));
  std::vector<cv::Mat> images(s.rig.size());
  std::vector<RenderTruth> truths(s.rig.size());
  TipFigure figure[2];
  double max_speed = 0;
  for (int f = 0; f < 250; ++f) {
    const double t = s.frame_time(static_cast<std::size_t>(f));
    max_speed = std::max(max_speed, s.tip_speed(t));
    for (std::size_t c = 0; c < s.rig.size(); ++c)
      truths[c] = renderer.render(s.rig.camera(c).model, s.rig.camera(c).T_world_cam, s.scene, t,
                                  static_cast<std::uint64_t>(f), static_cast<int>(c), images[c]);
    for (int d = 0; d < 2; ++d) {
      const auto& results = (d == 0 ? subpixel : thesis).track(images);
      for (std::size_t c = 0; c < s.rig.size(); ++c) {
        const MarkerTruth& truth = truths[c].markers[0];
        const MarkerDetection& tip = results[c][0];
        const bool unhidden = truth.in_image && truth.visible_fraction >= 0.999;
        figure[d].unhidden += unhidden ? 1 : 0;
        if (!tip.found()) continue;
        ASSERT_TRUE(truth.in_image) << "found a tip outside the image";
        figure[d].unhidden_found += unhidden ? 1 : 0;
        figure[d].sum_sq += (tip.pixel - truth.pixel).squaredNorm();
        ++figure[d].found;
      }
    }
  }
  std::printf("[ detection ] tip error RMS: sub-pixel %.4f px (%d found, %.1f %% of unhidden), thesis pipeline "
              "%.4f px (%d found, %.1f %% of unhidden); max tip speed %.2f m/s\n",
              figure[0].rms(), figure[0].found, 100 * figure[0].found_fraction(), figure[1].rms(), figure[1].found,
              100 * figure[1].found_fraction(), max_speed);
  RecordProperty("subpixel_tip_rms_px", std::to_string(figure[0].rms()));
  RecordProperty("thesis_tip_rms_px", std::to_string(figure[1].rms()));
  ASSERT_GT(max_speed, 0.4);  // hand speeds: the motion blur is real
  EXPECT_LE(figure[0].rms(), 0.1);
  EXPECT_GT(figure[0].found_fraction(), 0.85);
  // The thesis pipeline is far coarser (boundary pixels, ≈ 0.37 px) but must still track the tip.
  EXPECT_GT(figure[1].rms(), figure[0].rms());
  EXPECT_LT(figure[1].rms(), 1.0);
  EXPECT_GT(figure[1].found_fraction(), 0.8);
}

}  // namespace
}  // namespace tiptrack::vision
