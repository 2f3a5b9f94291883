// Thesis Table 8 against TRUTH (the accuracy benchmark): the simulated trial (core/fusion/sim_trial.hpp: 3DM-GX1
// unit, rendering of the four thesis-rig cameras, sub-pixel detection, robust N-view triangulation) for every
// seed × camera rate × trajectory, with the six filters run on the same inputs. Writes a markdown file with
// the tip RMS (median and inter-quartile range over the seeds) beside the thesis' Table 8 (which the thesis
// measured against its own vision, not the truth), the ESKF's consistency figures, and the command.
//
//   build/<dir>/tools/bench/bench_table8 [--seeds 20] [--first-seed 1] [--rates 20,16,10,5]
//       [--trajectories planar-path,hand-3d] [--duration 60] [--threads 1] [--out docs/fusion-table8.md]
//       [--csv out/table8.csv] [--min-pixel-sigma 0.03]
#include "tiptrack/fusion/sim_trial.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

using namespace tiptrack;
using namespace tiptrack::trial;

namespace {

const std::vector<std::string> kFilters = {"modified", "switch", "continuous", "eskf", "vision-only", "sdins-only"};

std::vector<std::string> split(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream stream(text);
  std::string item;
  while (std::getline(stream, item, ',')) out.push_back(item);
  return out;
}

struct Job {
  std::string trajectory;
  double fps;
  std::uint64_t seed;
};

struct Row {
  Job job;
  std::string filter;
  TrialMetrics metrics;
  int fixes = 0, frame_sets = 0;
  double fix_rms_mm = 0.0;
};

double quantile(std::vector<double> v, double q) {
  v.erase(std::remove_if(v.begin(), v.end(), [](double x) { return !std::isfinite(x); }), v.end());
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const double position = q * (v.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(position));
  const std::size_t hi = std::min(v.size() - 1, lo + 1);
  return v[lo] + (position - lo) * (v[hi] - v[lo]);
}

std::string cell(const std::vector<double>& v, const char* format = "%.3g") {
  const double median = quantile(v, 0.5);
  if (!std::isfinite(median)) return "n/a";
  char a[32], b[32], c[32];
  std::snprintf(a, sizeof a, format, median);
  std::snprintf(b, sizeof b, format, quantile(v, 0.25));
  std::snprintf(c, sizeof c, format, quantile(v, 0.75));
  return std::string("**") + a + "** (" + b + "–" + c + ")";
}

// Thesis Table 8 (mm RMS against the thesis' own vision, 20 fps camera data decimated).
const std::map<double, std::map<std::string, std::pair<double, double>>> kThesisTable8 = {
    {16.0, {{"modified", {0.9854, 0.1779}}, {"switch", {1.0076, 0.7851}}, {"continuous", {0.4320, 0.1386}}}},
    {10.0, {{"modified", {1.0883, 0.3197}}, {"switch", {1.2147, 0.8343}}, {"continuous", {0.5658, 0.2149}}}},
    {5.0, {{"modified", {1.4730, 1.5173}}, {"switch", {1.3278, 0.8755}}, {"continuous", {0.7257, 0.8025}}}},
};

}  // namespace

int main(int argc, char** argv) {
  int seeds = 20, threads = 1;
  std::uint64_t first_seed = 1;
  std::vector<double> rates = {20.0, 16.0, 10.0, 5.0};
  std::vector<std::string> trajectories = {"planar-path", "hand-3d"};
  double duration = 60.0;
  double min_pixel_sigma = SimTrialOptions{}.min_pixel_sigma_px;
  std::string out_path = "docs/fusion-table8.md", csv_path;
  std::string command = argv[0];
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "%s needs a value\n", arg.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (arg == "--seeds") seeds = std::stoi(next());
    else if (arg == "--first-seed") first_seed = std::stoull(next());
    else if (arg == "--rates") { rates.clear(); for (const auto& r : split(next())) rates.push_back(std::stod(r)); }
    else if (arg == "--trajectories") trajectories = split(next());
    else if (arg == "--duration") duration = std::stod(next());
    else if (arg == "--threads") threads = std::max(1, std::stoi(next()));
    else if (arg == "--min-pixel-sigma") min_pixel_sigma = std::stod(next());
    else if (arg == "--out") out_path = next();
    else if (arg == "--csv") csv_path = next();
    else {
      std::fprintf(stderr, "unknown argument %s\n", arg.c_str());
      return 2;
    }
    if (arg != "--out" && arg != "--csv") command += " " + arg + " " + argv[i];
  }

  std::vector<Job> jobs;
  for (const auto& trajectory : trajectories)
    for (const double fps : rates)
      for (int s = 0; s < seeds; ++s) jobs.push_back({trajectory, fps, first_seed + static_cast<std::uint64_t>(s)});

  std::vector<Row> rows;
  std::mutex mutex;
  std::atomic<std::size_t> next_job{0};
  const auto start = std::chrono::steady_clock::now();
  auto worker = [&] {
    for (;;) {
      const std::size_t j = next_job++;
      if (j >= jobs.size()) return;
      SimTrialOptions o;
      o.trajectory = jobs[j].trajectory;
      o.camera_fps = jobs[j].fps;
      o.seed = jobs[j].seed;
      o.duration_s = duration;
      o.min_pixel_sigma_px = min_pixel_sigma;
      const TrialInputs inputs = make_trial_inputs(o);
      TrialRunOptions run_options;
      run_options.keep_series = false;
      run_options.mean_tip_pcrb_m2 = mean_tip_pcrb(inputs);
      std::vector<Row> mine;
      for (const std::string& filter : kFilters) {
        Row row{jobs[j], filter, run_trial_filter(inputs, filter, run_options).metrics, inputs.vision.tip_fixes,
                inputs.vision.frame_sets, inputs.vision.fix_error_rms_m * 1e3};
        mine.push_back(row);
      }
      // The ESKF once more with every fix on time (latency 0), against the bound of on-time delivery
      // (pcrb.hpp: the bound depends on when the fixes arrive).
      TrialInputs on_time = inputs;
      set_camera_latency(on_time, 0.0);
      TrialRunOptions on_time_options = run_options;
      on_time_options.mean_tip_pcrb_m2 = mean_tip_pcrb(on_time);
      mine.push_back(Row{jobs[j], "eskf-on-time", run_trial_filter(on_time, "eskf", on_time_options).metrics,
                         inputs.vision.tip_fixes, inputs.vision.frame_sets, inputs.vision.fix_error_rms_m * 1e3});
      std::lock_guard<std::mutex> lock(mutex);
      rows.insert(rows.end(), mine.begin(), mine.end());
      const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      std::fprintf(stderr, "[%zu/%zu] %s %g fps seed %llu: eskf %.3f mm, %.0f s elapsed\n", rows.size() / (kFilters.size() + 1),
                   jobs.size(), jobs[j].trajectory.c_str(), jobs[j].fps,
                   static_cast<unsigned long long>(jobs[j].seed), mine[3].metrics.tip_rms_mm, elapsed);
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back(worker);
  for (auto& t : pool) t.join();
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  auto select = [&](const std::string& trajectory, double fps, const std::string& filter, auto field) {
    std::vector<double> v;
    for (const Row& r : rows)
      if (r.job.trajectory == trajectory && r.job.fps == fps && r.filter == filter) v.push_back(field(r));
    return v;
  };

  std::ostringstream md;
  md << "# Thesis Table 8 against the truth\n\n"
     << "Generated by `tools/bench/bench_table8.cpp` (do not edit by hand). Regenerate with\n\n```sh\n"
     << command << " --out " << out_path << "\n```\n\n"
     << "Each run: the simulated trial of `tiptrack sim-trial` (core/include/tiptrack/fusion/): " << duration
     << " s on the thesis rig, 3DM-GX1 unit (every error term, calibrated, output low-pass compensated), the four "
        "cameras rendered at the camera rate, sub-pixel detection, robust N-view triangulation, fixes delivered "
        "30 ms after mid-exposure; the six filters run on the same inputs. Seeds "
     << first_seed << "–" << first_seed + seeds - 1 << " (" << seeds << " per cell); " << rows.size() / (kFilters.size() + 1)
     << " trials in " << static_cast<int>(elapsed) << " s wall on " << threads << " thread(s).\n\n"
     << "Cells: tip RMS against the truth over every 100 Hz output, mm: **median** (inter-quartile range) over the "
        "seeds. The thesis' Table 8 (RMS, with its variance) measured its filters against its own vision on a "
        "hand-traced planar path, not against the truth, and has no 20 fps row.\n\n";
  for (const auto& trajectory : trajectories) {
    md << "## " << trajectory << "\n\n| camera rate |";
    for (const auto& f : kFilters) md << " " << f << " |";
    md << " thesis modified | thesis switch | thesis continuous |\n|---|";
    for (std::size_t i = 0; i < kFilters.size() + 3; ++i) md << "---|";
    md << "\n";
    for (const double fps : rates) {
      md << "| " << fps << " fps |";
      for (const auto& f : kFilters) md << " " << cell(select(trajectory, fps, f, [](const Row& r) { return r.metrics.tip_rms_mm; })) << " |";
      const auto thesis = kThesisTable8.find(fps);
      for (const char* f : {"modified", "switch", "continuous"}) {
        if (thesis == kThesisTable8.end()) { md << " – |"; continue; }
        char text[64];
        std::snprintf(text, sizeof text, " %.3f (var %.3f) |", thesis->second.at(f).first, thesis->second.at(f).second);
        md << text;
      }
      md << "\n";
    }
    md << "\nAttitude RMS, deg (median (IQR)):\n\n| camera rate |";
    for (const auto& f : kFilters) if (f != "vision-only") md << " " << f << " |";
    md << "\n|---|";
    for (std::size_t i = 0; i + 1 < kFilters.size(); ++i) md << "---|";
    md << "\n";
    for (const double fps : rates) {
      md << "| " << fps << " fps |";
      for (const auto& f : kFilters)
        if (f != "vision-only") md << " " << cell(select(trajectory, fps, f, [](const Row& r) { return r.metrics.attitude_rms_deg; })) << " |";
      md << "\n";
    }
    md << "\nESKF in detail (median (IQR) over the seeds; NEES and NIS of the tip, 3 dof; PCRB efficiency = tip RMS / "
          "√(mean PCRB), the bound for the fixes as delivered (pcrb.hpp); \"on time\": the same inputs with every fix "
          "delivered at its exposure epoch, against its own bound):\n\n| camera rate | tip RMS mm | attitude RMS deg | tip p95 mm | tip max mm | NEES mean | NIS mean | PCRB efficiency | output Hz | "
          "samples > 1 mm unalarmed | fix RMS mm | fixes / frame sets |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const double fps : rates) for (const char* variant : {"eskf", "eskf-on-time"}) {
      const auto e = [&](auto field) { return select(trajectory, fps, variant, field); };
      std::vector<double> fixes = e([](const Row& r) { return static_cast<double>(r.fixes) / r.frame_sets; });
      md << "| " << fps << " fps" << (std::string(variant) == "eskf" ? "" : ", on time") << " | "
         << cell(e([](const Row& r) { return r.metrics.tip_rms_mm; })) << " | "
         << cell(e([](const Row& r) { return r.metrics.attitude_rms_deg; })) << " | "
         << cell(e([](const Row& r) { return r.metrics.tip_p95_mm; })) << " | "
         << cell(e([](const Row& r) { return r.metrics.tip_max_mm; })) << " | "
         << cell(e([](const Row& r) { return r.metrics.nees_mean; })) << " | "
         << cell(e([](const Row& r) { return r.metrics.nis_mean; })) << " | "
         << cell(e([](const Row& r) { return r.metrics.pcrb_efficiency; })) << " | "
         << cell(e([](const Row& r) { return r.metrics.output_rate_hz; }), "%.1f") << " | "
         << cell(e([](const Row& r) { return static_cast<double>(r.metrics.alarm_missed_samples); }), "%.0f") << " | "
         << cell(e([](const Row& r) { return r.fix_rms_mm; })) << " | " << cell(fixes) << " |\n";
    }
    md << "\n";
  }
  std::ofstream(out_path) << md.str();
  std::fprintf(stderr, "wrote %s (%.0f s)\n", out_path.c_str(), elapsed);
  if (!csv_path.empty()) {
    std::ofstream csv(csv_path);
    csv << "trajectory,fps,seed,filter,tip_rms_mm,tip_p95_mm,tip_max_mm,attitude_rms_deg,output_rate_hz,nees_mean,"
           "nis_mean,pcrb_efficiency,alarm_missed_samples,alarm_episodes,fixes,frame_sets,fix_rms_mm\n";
    for (const Row& r : rows) {
      csv << r.job.trajectory << ',' << r.job.fps << ',' << r.job.seed << ',' << r.filter << ',' << r.metrics.tip_rms_mm
          << ',' << r.metrics.tip_p95_mm << ',' << r.metrics.tip_max_mm << ',' << r.metrics.attitude_rms_deg << ','
          << r.metrics.output_rate_hz << ',' << r.metrics.nees_mean << ',' << r.metrics.nis_mean << ','
          << r.metrics.pcrb_efficiency << ',' << r.metrics.alarm_missed_samples << ',' << r.metrics.alarm_episodes.size()
          << ',' << r.fixes << ',' << r.frame_sets << ',' << r.fix_rms_mm << '\n';
    }
  }
  return 0;
}
