// Tip detection on rendered frames of the thesis rig: image error against the truth, and time per frame.
//
//   bench_detection accuracy [--frames N] [--seed S] [--interlaced] [--subframes K]
//     Renders N frame sets of the thesis scenario (render_thesis_scenario.hpp: 4 cameras, the default pen on a
//     hand-3d trajectory, 20 frames/s, 1/60 s exposure with motion blur, default defocus and noise) and tracks
//     the tip and the shaft marker in all cameras with a FrameSetTracker per detector. Prints, per detector and
//     marker, the image error against the truth (projection of the sphere centre at mid-exposure): RMS
//     (√mean|e|²), p95 and max of |e| over the found detections, the found fraction over the (camera, frame)
//     pairs whose marker is in the image and unhidden, the statuses of the others, and the tip speed
//     distribution.
//   bench_detection timing [--frames N] [--repeat R] [--seed S] [--save DIR]
//     Renders N frames of camera 1 and times, on one thread, each detector on the full frame (sub-pixel: blob
//     search + window detection at the brightest blob, i.e. an acquisition; thesis: the pipeline on the whole
//     frame) and in the tracking window (21×21 px centred within ±2 px of the tip, i.e. steady-state
//     tracking), and the MarkerTracker's steady state. With --save DIR it writes DIR/frames.npy (N,H,W uint8), DIR/windows.npy (N,4 int32: x, y, w,
//     h), DIR/truth.npy (N,2), DIR/unhidden.npy (N, uint8) and DIR/cpp.json (timings and the C++ thesis/
//     sub-pixel estimates per frame) for tools/bench/bench_detection.py. The thesis pipeline is a windowed
//     method (thesis §3.3.4: "a masking window is chosen around the initial guess"); on a whole frame its
//     contrast stretch and relative thresholds see only noise, so its full-frame row times the pipeline but
//     finds (almost) nothing: the tracker re-acquires with the blob search instead (detect_tracker.hpp).
#include "tiptrack/vision/detect_frame_set.hpp"
#include "tiptrack/vision/render_thesis_scenario.hpp"

#include <opencv2/core.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

using namespace tiptrack;
using namespace tiptrack::vision;

namespace {

struct Args {
  std::string mode;
  int frames = -1;
  int repeat = 5;
  std::uint64_t seed = 1;
  bool interlaced = false;
  int subframes = -1;
  std::string save;
};

Args parse(int argc, char** argv) {
  Args a;
  if (argc < 2) throw std::invalid_argument("usage: bench_detection accuracy|timing [options]");
  a.mode = argv[1];
  for (int i = 2; i < argc; ++i) {
    const std::string k = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) throw std::invalid_argument(k + " needs a value");
      return argv[++i];
    };
    if (k == "--frames") a.frames = std::stoi(value());
    else if (k == "--repeat") a.repeat = std::stoi(value());
    else if (k == "--seed") a.seed = std::stoull(value());
    else if (k == "--interlaced") a.interlaced = true;
    else if (k == "--subframes") a.subframes = std::stoi(value());
    else if (k == "--save") a.save = value();
    else throw std::invalid_argument("unknown option " + k);
  }
  return a;
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const double pos = q * (v.size() - 1);
  const std::size_t lo = static_cast<std::size_t>(std::floor(pos));
  const std::size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (pos - lo) * (v[hi] - v[lo]);
}

struct ErrorStats {
  std::vector<double> errors;  ///< of every found detection whose truth is in the image
  int eligible = 0;      ///< truth in the image (≥ 5 px from the border) and unhidden (visible ≥ 99.9 %)
  int found = 0;         ///< eligible and found
  int found_partly_hidden = 0;  ///< found with 1 % to 99.9 % hidden (their errors are in `errors`)
  int false_found = 0;   ///< found with the truth out of the image or ≥ 99 % hidden
  std::map<std::string, int> missed;  ///< status of eligible but not found

  void print(const char* name) const {
    double sum_sq = 0;
    for (double e : errors) sum_sq += e * e;
    const double rms = errors.empty() ? std::nan("") : std::sqrt(sum_sq / errors.size());
    std::printf("  %-16s RMS %.4f px  p95 %.4f px  max %.3f px (%zu found)  found %d/%d = %.2f %% of unhidden; found "
                "partly hidden %d, found hidden/out %d;", name, rms, percentile(errors, 0.95),
                errors.empty() ? std::nan("") : *std::max_element(errors.begin(), errors.end()), errors.size(), found,
                eligible, 100.0 * found / std::max(eligible, 1), found_partly_hidden, false_found);
    if (!missed.empty()) {
      std::printf("  missed:");
      for (const auto& [status, count] : missed) std::printf(" %s %d", status.c_str(), count);
    }
    std::printf("\n");
  }
};

int run_accuracy(const Args& args) {
  DetectionScenarioOptions so;
  so.seed = args.seed;
  so.render.exposure.interlaced = args.interlaced;
  if (args.subframes > 0) so.render.exposure.subframes = args.subframes;
  const DetectionScenario s = make_thesis_detection_scenario(so);
  const int frames = args.frames > 0 ? args.frames : 2000;
  const std::size_t cameras = s.rig.size(), markers = s.scene.tool.markers.size();
  FrameRenderer renderer(s.render);
  TrackerOptions base;
  base.subpixel.interlaced_fields = args.interlaced;  // the sub-pixel detector's field-averaged centroid
  FrameSetTracker subpixel(cameras, ranked_marker_options(DetectorKind::kSubpixel, markers, base));
  FrameSetTracker thesis(cameras, ranked_marker_options(DetectorKind::kThesis, markers));
  std::vector<cv::Mat> images(cameras);
  std::vector<RenderTruth> truths(cameras);
  std::vector<ErrorStats> stats(2 * markers);  // [detector][marker]
  std::vector<double> speeds, image_speeds;
  const auto t_start = std::chrono::steady_clock::now();
  for (int f = 0; f < frames; ++f) {
    const double t = s.frame_time(static_cast<std::size_t>(f));
    speeds.push_back(s.tip_speed(t));
    for (std::size_t c = 0; c < cameras; ++c) {
      truths[c] = renderer.render(s.rig.camera(c).model, s.rig.camera(c).T_world_cam, s.scene, t,
                                  static_cast<std::uint64_t>(f), static_cast<int>(c), images[c]);
    }
    // Image speed of the tip in camera 1 (px/s), from the truth 1 ms apart.
    {
      const CameraModel& m = s.rig.camera(0).model;
      const Eigen::Isometry3d T_cam_world = s.rig.camera(0).T_world_cam.inverse(Eigen::Isometry);
      const Vec3 a = T_cam_world * s.scene.T_world_tool(t - 5e-4).translation();
      const Vec3 b = T_cam_world * s.scene.T_world_tool(t + 5e-4).translation();
      image_speeds.push_back((m.project(b) - m.project(a)).norm() / 1e-3);
    }
    for (int d = 0; d < 2; ++d) {
      const auto& results = (d == 0 ? subpixel : thesis).track(images);
      for (std::size_t c = 0; c < cameras; ++c) {
        for (std::size_t m = 0; m < markers; ++m) {
          const MarkerTruth& truth = truths[c].markers[m];
          const MarkerDetection& r = results[c][m];
          ErrorStats& st = stats[d * markers + m];
          const bool inside = truth.in_image && truth.pixel.x() >= 5 && truth.pixel.y() >= 5 &&
                              truth.pixel.x() <= s.rig.camera(c).model.intrinsics().width - 6 &&
                              truth.pixel.y() <= s.rig.camera(c).model.intrinsics().height - 6;
          const bool unhidden = inside && truth.visible_fraction >= 0.999;
          if (unhidden) {
            ++st.eligible;
            if (r.found()) ++st.found;
            else ++st.missed[to_string(r.status)];
          }
          if (r.found()) {
            if (truth.in_image && truth.visible_fraction > 0.01) st.errors.push_back((r.pixel - truth.pixel).norm());
            if (!truth.in_image || truth.visible_fraction <= 0.01) ++st.false_found;
            else if (!unhidden && inside) ++st.found_partly_hidden;
          }
        }
      }
    }
  }
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  std::printf("thesis rig, %s seed %llu, %d frame sets at %.0f Hz (%.1f s), exposure %.4f s, %d sub-frames, %s, "
              "defocus sigma %.2f px, read noise %.2f DN, %.0f e-/DN\n",
              s.trajectory->name().c_str(), static_cast<unsigned long long>(args.seed), frames, 1.0 / s.frame_period_s,
              frames * s.frame_period_s, s.render.exposure.exposure_s, s.render.exposure.subframes,
              s.render.exposure.interlaced ? "interlaced" : "progressive", s.render.sensor.defocus_sigma_px,
              s.render.sensor.read_noise_dn, s.render.sensor.electrons_per_dn);
  std::printf("tip speed (m/s): median %.3f  p95 %.3f  max %.3f;  tip image speed in camera 1 (px/s): median %.1f  p95 "
              "%.1f  max %.1f (blur length over the exposure: p95 %.2f px)\n",
              percentile(speeds, 0.5), percentile(speeds, 0.95), *std::max_element(speeds.begin(), speeds.end()),
              percentile(image_speeds, 0.5), percentile(image_speeds, 0.95),
              *std::max_element(image_speeds.begin(), image_speeds.end()),
              percentile(image_speeds, 0.95) * s.render.exposure.exposure_s);
  std::printf("error |estimate - truth| (truth: projection of the sphere centre at mid-exposure) over all found (camera, "
              "frame) pairs; found fraction over the pairs with the marker in the image (>= 5 px from the border) and "
              "unhidden (by the other marker: visible >= 99.9 %%):\n");
  const char* names[2] = {"sub-pixel", "thesis"};
  for (int d = 0; d < 2; ++d) {
    for (std::size_t m = 0; m < markers; ++m) {
      const std::string label = std::string(names[d]) + " " + s.scene.tool.markers[m].name;
      stats[d * markers + m].print(label.c_str());
    }
  }
  std::printf("(%.1f s)\n", elapsed);
  return 0;
}

// ---- timing -------------------------------------------------------------------------------------------------

void write_npy(const std::string& path, const char* descr, const std::vector<std::size_t>& shape, const void* data,
               std::size_t bytes) {
  std::string dims;
  for (std::size_t k = 0; k < shape.size(); ++k) dims += std::to_string(shape[k]) + (shape.size() == 1 || k + 1 < shape.size() ? "," : "");
  std::string header = "{'descr': '" + std::string(descr) + "', 'fortran_order': False, 'shape': (" + dims + "), }";
  const std::size_t total = 10 + header.size() + 1;
  header.append((64 - total % 64) % 64, ' ');
  header.push_back('\n');
  std::ofstream out(path, std::ios::binary);
  if (!out) throw std::runtime_error("cannot write " + path);
  const unsigned char magic[8] = {0x93, 'N', 'U', 'M', 'P', 'Y', 1, 0};
  out.write(reinterpret_cast<const char*>(magic), 8);
  const std::uint16_t length = static_cast<std::uint16_t>(header.size());
  out.write(reinterpret_cast<const char*>(&length), 2);
  out << header;
  out.write(static_cast<const char*>(data), static_cast<std::streamsize>(bytes));
}

template <class F>
double time_per_call_us(int repeat, std::size_t calls, F&& body) {
  double best = 1e300;  // best of `repeat` passes: the least disturbed by the other processes of the machine
  for (int r = 0; r < repeat; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    body();
    const double us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
    best = std::min(best, us / calls);
  }
  return best;
}

int run_timing(const Args& args) {
  cv::setNumThreads(1);
  DetectionScenarioOptions so;
  so.seed = args.seed;
  const DetectionScenario s = make_thesis_detection_scenario(so);
  const int frames = args.frames > 0 ? args.frames : 500;
  const RigCamera& camera = s.rig.camera(0);
  FrameRenderer renderer(s.render);
  std::vector<cv::Mat> images(static_cast<std::size_t>(frames));
  std::vector<Vec2> truth(static_cast<std::size_t>(frames));
  std::vector<unsigned char> unhidden(static_cast<std::size_t>(frames));
  for (int f = 0; f < frames; ++f) {
    const RenderTruth& rt = renderer.render(camera.model, camera.T_world_cam, s.scene, s.frame_time(f),
                                            static_cast<std::uint64_t>(f), 0, images[static_cast<std::size_t>(f)]);
    truth[static_cast<std::size_t>(f)] = rt.markers[0].pixel;
    unhidden[static_cast<std::size_t>(f)] = rt.markers[0].in_image && rt.markers[0].visible_fraction >= 0.999;
  }
  // Tracking windows: 21×21 centred within ±2 px of the tip (a tracker's prediction error; centring them on
  // the previous frame's position instead would put the shaft marker nearer the centre in fast frames).
  const cv::Size image_size = images[0].size();
  std::vector<cv::Rect> windows(static_cast<std::size_t>(frames));
  std::mt19937_64 rng(args.seed);
  std::uniform_real_distribution<double> prediction_error(-2.0, 2.0);
  for (int f = 0; f < frames; ++f) {
    const Vec2 centre = truth[static_cast<std::size_t>(f)] + Vec2(prediction_error(rng), prediction_error(rng));
    windows[static_cast<std::size_t>(f)] = centred_window(centre.allFinite() ? centre : Vec2(160, 120), cv::Size(21, 21), image_size);
  }

  SubpixelDetector subpixel;
  ThesisDetector thesis;
  std::vector<MarkerDetection> sub_roi(static_cast<std::size_t>(frames)), thesis_roi(static_cast<std::size_t>(frames)),
      thesis_full(static_cast<std::size_t>(frames)), sub_full(static_cast<std::size_t>(frames));
  const std::size_t n = static_cast<std::size_t>(frames);
  const cv::Rect whole(0, 0, image_size.width, image_size.height);
  const double sub_roi_us = time_per_call_us(args.repeat, n, [&] {
    for (std::size_t f = 0; f < n; ++f) sub_roi[f] = subpixel.detect(images[f], windows[f]);
  });
  const double sub_full_us = time_per_call_us(args.repeat, n, [&] {
    for (std::size_t f = 0; f < n; ++f) {
      const std::vector<BlobCandidate>& blobs = subpixel.find_blobs(images[f]);
      sub_full[f] = blobs.empty() ? MarkerDetection{}
                                  : subpixel.detect(images[f], centred_window(blobs[0].centroid, cv::Size(21, 21), image_size));
    }
  });
  const double thesis_roi_us = time_per_call_us(args.repeat, n, [&] {
    for (std::size_t f = 0; f < n; ++f) thesis_roi[f] = thesis.detect(images[f], windows[f]);
  });
  const double thesis_full_us = time_per_call_us(std::max(1, args.repeat / 2), n, [&] {
    for (std::size_t f = 0; f < n; ++f) thesis_full[f] = thesis.detect(images[f], whole);
  });
  MarkerTracker tracker;
  tracker.start(truth[0]);
  const double tracker_us = time_per_call_us(1, n, [&] {
    for (std::size_t f = 0; f < n; ++f) tracker.track(images[f]);
  });

  // RMS over the found detections of unhidden tips (a bare detector has no tracker gates: with the shaft
  // marker hiding the tip it reports the shaft).
  auto rms_of = [&](const std::vector<MarkerDetection>& d, int* found) {
    double sum = 0;
    *found = 0;
    for (std::size_t f = 0; f < n; ++f)
      if (d[f].found() && unhidden[f]) {
        sum += (d[f].pixel - truth[f]).squaredNorm();
        ++*found;
      }
    return std::sqrt(sum / std::max(*found, 1));
  };
  int found_sub_roi, found_thesis_roi, found_thesis_full, found_sub_full;
  const double rms_sub_roi = rms_of(sub_roi, &found_sub_roi), rms_thesis_roi = rms_of(thesis_roi, &found_thesis_roi);
  const double rms_thesis_full = rms_of(thesis_full, &found_thesis_full), rms_sub_full = rms_of(sub_full, &found_sub_full);
  std::printf("camera 1 of the thesis rig, %dx%d px, %d rendered frames (%s seed %llu), one thread, best of %d passes\n",
              image_size.width, image_size.height, frames, s.trajectory->name().c_str(),
              static_cast<unsigned long long>(args.seed), args.repeat);
  int unhidden_count = 0;
  for (unsigned char u : unhidden) unhidden_count += u;
  std::printf("  %-34s %10s %12s %14s %10s\n", "detector / region", "us/frame", "frames/s", "found/unhidden", "RMS px");
  auto row = [&](const char* name, double us, int found, double rms) {
    if (found >= 0) std::printf("  %-34s %10.2f %12.0f %7d/%-6d %10.4f\n", name, us, 1e6 / us, found, unhidden_count, rms);
    else std::printf("  %-34s %10.2f %12.0f\n", name, us, 1e6 / us);
  };
  row("sub-pixel, ROI 21x21", sub_roi_us, found_sub_roi, rms_sub_roi);
  row("sub-pixel, full frame (search+ROI)", sub_full_us, found_sub_full, rms_sub_full);
  row("thesis C++, ROI 21x21", thesis_roi_us, found_thesis_roi, rms_thesis_roi);
  row("thesis C++, full frame", thesis_full_us, found_thesis_full, rms_thesis_full);
  row("sub-pixel MarkerTracker::track", tracker_us, -1, std::nan(""));

  if (!args.save.empty()) {
    std::vector<unsigned char> pixels(n * image_size.area());
    for (std::size_t f = 0; f < n; ++f) std::memcpy(&pixels[f * image_size.area()], images[f].data, image_size.area());
    write_npy(args.save + "/frames.npy", "|u1", {n, static_cast<std::size_t>(image_size.height), static_cast<std::size_t>(image_size.width)},
              pixels.data(), pixels.size());
    std::vector<std::int32_t> w(4 * n);
    std::vector<double> tr(2 * n);
    for (std::size_t f = 0; f < n; ++f) {
      w[4 * f] = windows[f].x; w[4 * f + 1] = windows[f].y; w[4 * f + 2] = windows[f].width; w[4 * f + 3] = windows[f].height;
      tr[2 * f] = truth[f].x(); tr[2 * f + 1] = truth[f].y();
    }
    write_npy(args.save + "/windows.npy", "<i4", {n, 4}, w.data(), w.size() * 4);
    write_npy(args.save + "/truth.npy", "<f8", {n, 2}, tr.data(), tr.size() * 8);
    write_npy(args.save + "/unhidden.npy", "|u1", {n}, unhidden.data(), n);
    std::ofstream json(args.save + "/cpp.json");
    auto list = [&](const std::vector<MarkerDetection>& d) {
      std::string out = "[";
      char buffer[64];
      for (std::size_t f = 0; f < n; ++f) {
        if (d[f].found()) std::snprintf(buffer, sizeof buffer, "[%.9f, %.9f]", d[f].pixel.x(), d[f].pixel.y());
        else std::snprintf(buffer, sizeof buffer, "null");
        out += buffer;
        out += f + 1 < n ? ", " : "]";
      }
      return out;
    };
    json << "{\n  \"frames\": " << n << ",\n  \"us_per_frame\": {\"subpixel_roi\": " << sub_roi_us
         << ", \"subpixel_full\": " << sub_full_us << ", \"thesis_roi\": " << thesis_roi_us
         << ", \"thesis_full\": " << thesis_full_us << "},\n  \"thesis_roi\": " << list(thesis_roi)
         << ",\n  \"thesis_full\": " << list(thesis_full) << ",\n  \"subpixel_roi\": " << list(sub_roi) << "\n}\n";
    std::printf("saved frames, windows, truth and C++ results to %s\n", args.save.c_str());
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const Args args = parse(argc, argv);
    if (args.mode == "accuracy") return run_accuracy(args);
    if (args.mode == "timing") return run_timing(args);
    throw std::invalid_argument("mode must be accuracy or timing (got " + args.mode + ")");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_detection: %s\n", e.what());
    return 2;
  }
}
