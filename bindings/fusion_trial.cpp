// Python bindings of the simulated trial (core/fusion: sim_trial.hpp, trial_inputs.hpp): the simulated trial (render → detect → triangulate → filter → metrics).
//   inputs = _core.sim_trial_inputs(trajectory="hand-3d", duration_s=60, camera_fps=16, seed=1,
//                                   occlusions=[(1, 10.0, 12.0)], progress=callable)
//   run = _core.run_trial_filter(inputs, "eskf")   # dict: metrics and per-epoch series (numpy)
// Camera indices are 0-based here; the CLI spells camera 1 "cam1". SI units; the metrics carry their units in
// their names (mm, deg, Hz). The work runs without the GIL; progress(fraction) is called with it, at most
// every 1 % of the frame sets.
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "numpy_arrays.hpp"
#include "tiptrack/fusion/sim_trial.hpp"

#include <cmath>
#include <memory>
#include <string>
#include <tuple>
#include "tiptrack/fusion/integrity_monitor.hpp"

#include <vector>

namespace py = pybind11;
using namespace tiptrack;
using namespace tiptrack::trial;
using tiptrack::bindings::as_value_error;
using tiptrack::bindings::DoubleArray;

namespace {

vision::DetectorKind detector_of(const std::string& name) {
  if (name == "subpixel") return vision::DetectorKind::kSubpixel;
  if (name == "thesis") return vision::DetectorKind::kThesis;
  throw py::value_error("detector must be 'subpixel' or 'thesis' (got '" + name + "')");
}

py::dict metrics_dict(const TrialMetrics& m) {
  py::dict d;
  d["tip_rms_mm"] = m.tip_rms_mm;
  d["tip_p95_mm"] = m.tip_p95_mm;
  d["tip_max_mm"] = m.tip_max_mm;
  d["attitude_rms_deg"] = m.attitude_rms_deg;
  d["output_rate_hz"] = m.output_rate_hz;
  d["nees_mean"] = m.nees_mean;
  d["nis_mean"] = m.nis_mean;
  d["pcrb_efficiency"] = m.pcrb_efficiency;
  py::list episodes;
  for (const AlarmEpisode& e : m.alarm_episodes) {
    py::dict episode;
    episode["start_s"] = e.start_s;
    episode["end_s"] = e.end_s;
    episode["max_true_error_mm"] = e.max_true_error_mm;
    episodes.append(episode);
  }
  d["alarm_episodes"] = episodes;
  d["alarm_missed_samples"] = m.alarm_missed_samples;
  d["samples"] = m.samples;
  d["alarm_samples"] = m.alarm_samples;
  d["fixes_accepted"] = m.fixes_accepted;
  d["fixes_rejected"] = m.fixes_rejected;
  d["shafts_accepted"] = m.shafts_accepted;
  d["reinitializations"] = m.reinitializations;
  const TrialContinuity& c = m.continuity;
  py::dict continuity;
  continuity["normal_running_s"] = c.normal_running_s;
  continuity["false_episodes"] = c.false_episodes;
  continuity["false_episodes_per_minute"] = c.false_episodes_per_minute;
  continuity["shortest_false_episode_s"] = c.shortest_false_episode_s;
  continuity["longest_false_episode_s"] = c.longest_false_episode_s;
  continuity["false_alarm_s"] = c.false_alarm_s;
  continuity["alarm_share"] = c.alarm_share;
  continuity["state_changes"] = c.state_changes;
  continuity["shortest_state_interval_s"] = c.shortest_state_interval_s;
  continuity["max_state_changes_per_second"] = c.max_state_changes_per_second;
  continuity["missed_samples"] = c.missed_samples;
  continuity["false_episode_durations_s"] = c.false_episode_durations_s;
  d["continuity"] = continuity;
  return d;
}

DoubleArray array_of(const std::vector<double>& v) {
  DoubleArray a(static_cast<py::ssize_t>(v.size()));
  std::copy(v.begin(), v.end(), a.mutable_data());
  return a;
}

py::dict vision_dict(const VisionSummary& v) {
  py::dict d;
  d["frame_sets"] = v.frame_sets;
  d["tip_fixes"] = v.tip_fixes;
  d["shaft_fixes"] = v.shaft_fixes;
  d["tips_found_per_camera"] = v.tips_found_per_camera;
  d["fix_error_rms_mm"] = v.fix_error_rms_m * 1e3;
  d["fix_error_max_mm"] = v.fix_error_max_m * 1e3;
  d["mean_cameras_used"] = v.mean_cameras_used;
  d["fix_nees_mean"] = v.fix_nees_mean;
  return d;
}

std::shared_ptr<TrialInputs> make_inputs(const std::string& rig, const std::string& trajectory, double duration_s,
                                         double camera_fps, std::uint64_t seed,
                                         const std::vector<std::tuple<int, double, double>>& occlusions,
                                         const std::string& detector, const std::string& imu_spec_path,
                                         double camera_latency_s, bool compensate_bandwidth, bool shaft_direction,
                                         const std::string& filter, double min_pixel_sigma_px,
                                         const py::object& progress, double gyro_calibration_scale_error,
                                         double accel_calibration_scale_error) {
  SimTrialOptions o;
  o.rig = rig;
  o.trajectory = trajectory;
  o.filter = filter;
  o.duration_s = duration_s;
  o.camera_fps = camera_fps;
  o.seed = seed;
  for (const auto& [camera, start, end] : occlusions) o.occlusions.push_back(CameraOcclusion{camera, start, end});
  o.detector = detector_of(detector);
  o.imu_spec_path = imu_spec_path;
  o.camera_latency_s = camera_latency_s;
  o.compensate_bandwidth = compensate_bandwidth;
  o.shaft_direction = shaft_direction;
  o.min_pixel_sigma_px = min_pixel_sigma_px;
  o.gyro_calibration_scale_error = gyro_calibration_scale_error;
  o.accel_calibration_scale_error = accel_calibration_scale_error;
  TrialProgress callback;
  double reported = -1.0;
  if (!progress.is_none()) {
    callback = [&progress, &reported](double fraction) {
      if (fraction - reported < 0.01 && fraction < 1.0) return;
      reported = fraction;
      py::gil_scoped_acquire acquire;
      progress(fraction);
    };
  }
  return as_value_error([&] {
    py::gil_scoped_release release;
    return std::make_shared<TrialInputs>(make_trial_inputs(o, callback));
  });
}

py::dict run_filter(const TrialInputs& inputs, const std::string& filter, bool pcrb, bool keep_series,
                    const py::object& mean_tip_pcrb_m2, const py::object& integrity) {
  TrialRunOptions options;
  if (!integrity.is_none()) options.integrity = integrity.cast<fusion::IntegrityOptions>();
  options.pcrb = pcrb;
  options.keep_series = keep_series;
  if (!mean_tip_pcrb_m2.is_none()) options.mean_tip_pcrb_m2 = mean_tip_pcrb_m2.cast<double>();
  const TrialRun run = as_value_error([&] {
    py::gil_scoped_release release;
    return run_trial_filter(inputs, filter, options);
  });
  py::dict d;
  d["filter"] = run.filter;
  d["metrics"] = metrics_dict(run.metrics);
  if (keep_series) {
    py::dict s;
    s["t_s"] = array_of(run.series.t_s);
    s["tip_error_m"] = array_of(run.series.tip_error_m);
    s["attitude_error_rad"] = array_of(run.series.attitude_error_rad);
    s["tip_bound_m"] = array_of(run.series.tip_bound_m);
    py::array_t<bool> alarm(static_cast<py::ssize_t>(run.series.alarm.size()));
    for (std::size_t i = 0; i < run.series.alarm.size(); ++i) alarm.mutable_data()[i] = run.series.alarm[i] != 0;
    s["alarm"] = alarm;
    d["series"] = s;
  }
  return d;
}

}  // namespace

void bind_fusion_trial(py::module_& m) {
  py::class_<TrialInputs, std::shared_ptr<TrialInputs>>(
      m, "TrialInputs", "The measured world of one simulated trial (IMU stream, camera fixes, truth).")
      .def_property_readonly("epochs", &TrialInputs::epochs)
      .def_property_readonly("vision", [](const TrialInputs& in) { return vision_dict(in.vision); })
      .def_property_readonly("tip_t_s",
                             [](const TrialInputs& in) {
                               std::vector<double> t;
                               for (const auto& tip : in.tips) t.push_back(ns_to_seconds(tip.t_ns));
                               return array_of(t);
                             })
      .def_property_readonly("seed", [](const TrialInputs& in) { return in.options.seed; })
      .def_property_readonly("camera_fps", [](const TrialInputs& in) { return in.options.camera_fps; })
      .def_property_readonly("trajectory", [](const TrialInputs& in) { return in.options.trajectory; })
      .def_property_readonly("duration_s", [](const TrialInputs& in) { return in.options.duration_s; })
      .def_property_readonly("max_true_rate_dps", [](const TrialInputs& in) {
        double largest = 0.0;
        for (const KinematicState& s : in.imu_truth) largest = std::max(largest, s.omega_b.norm());
        return largest * 180.0 / M_PI;
      });

  m.def("sim_trial_inputs", &make_inputs, py::arg("rig") = "thesis", py::arg("trajectory") = "hand-3d",
        py::arg("duration_s") = 60.0, py::arg("camera_fps") = 16.0, py::arg("seed") = 1,
        py::arg("occlusions") = std::vector<std::tuple<int, double, double>>{}, py::arg("detector") = "subpixel",
        py::arg("imu_spec_path") = "", py::arg("camera_latency_s") = 0.03, py::arg("compensate_bandwidth") = true,
        py::arg("shaft_direction") = true, py::arg("filter") = "eskf",
        py::arg("min_pixel_sigma_px") = SimTrialOptions{}.min_pixel_sigma_px, py::arg("progress") = py::none(),
        py::arg("gyro_calibration_scale_error") = 0.0, py::arg("accel_calibration_scale_error") = 0.0,
        "Render, detect and triangulate a simulated trial (occlusions: (camera 0-based, start_s, end_s); "
        "*_calibration_scale_error: the scale error a corrupted IMU calibration leaves, 0.01 = 1 %). "
        "ValueError naming the field for invalid settings.");
  m.def("run_trial_filter", &run_filter, py::arg("inputs"), py::arg("filter"), py::arg("pcrb") = true,
        py::arg("keep_series") = true, py::arg("mean_tip_pcrb_m2") = py::none(), py::arg("integrity") = py::none(),
        "Run one filter (tip_filter_names()) over TrialInputs: {'filter', 'metrics', 'series'}; integrity: an "
        "IntegrityOptions (default: the monitor's defaults). metrics['continuity']: false-alarm episodes and "
        "the alarm's share of normal running (core/fusion/trial_continuity.hpp).");
  m.def("trial_filter_names", [] { return fusion::TipFilterFactory{}.names(); },
        "The filter names the trial accepts (the C++ factory's).");
}
