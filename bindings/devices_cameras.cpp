// tiptrack._core camera acquisition and emulated GigE cameras (core/include/tiptrack/devices/).
// Images cross as uint8 numpy arrays: a frame set as (N, H, W) with t_ns (N,) int64 (device timestamps: the
// emulated cameras stamp simulated time) and frame_id (N,) uint64. Calls that wait (open, start, read) run
// without the GIL. A CameraError from the core is raised as _core.CameraError with args (kind, device, message,
// code); kind is one of 'not_found', 'timeout', 'protocol', 'rejected', 'disconnected'.
#include "numpy_arrays.hpp"

#include "tiptrack/devices/aravis_camera.hpp"
#include "tiptrack/devices/aravis_discovery.hpp"
#include "tiptrack/devices/camera_error.hpp"
#include "tiptrack/devices/camera_set.hpp"
#include "tiptrack/devices/emulated_camera_feed.hpp"
#include "tiptrack/devices/emulated_gige_camera.hpp"
#include "tiptrack/devices/v4l2_camera.hpp"

#include <pybind11/stl.h>

#include <cmath>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

namespace py = pybind11;
using namespace tiptrack::devices;

namespace {

std::chrono::nanoseconds seconds_to_ns(double seconds, const char* what) {
  if (!(std::isfinite(seconds) && seconds >= 0)) throw py::value_error(std::string(what) + " must be a finite number of seconds >= 0");
  return std::chrono::nanoseconds(static_cast<std::int64_t>(std::llround(seconds * 1e9)));
}

TriggerMode trigger_named(const std::string& name) {
  if (name == "free_run") return TriggerMode::kFreeRun;
  if (name == "software") return TriggerMode::kSoftware;
  if (name == "hardware") return TriggerMode::kHardware;
  throw py::value_error("trigger must be 'free_run', 'software' or 'hardware' (got '" + name + "')");
}

py::dict identity_dict(const CameraIdentity& id) {
  py::dict d;
  d["id"] = id.id;
  d["protocol"] = id.protocol;
  d["vendor"] = id.vendor;
  d["model"] = id.model;
  d["serial_number"] = id.serial_number;
  d["firmware"] = id.firmware;
  d["width"] = id.width;
  d["height"] = id.height;
  return d;
}

py::dict camera_counters_dict(const CameraCounters& c) {
  py::dict d;
  d["frames"] = c.frames;
  d["dropped"] = c.dropped;
  d["incomplete"] = c.incomplete;
  d["underruns"] = c.underruns;
  return d;
}

/// A CameraSet over Aravis or V4L2 cameras, and what it needs to hand frame sets to numpy.
class PyCameraSet {
 public:
  explicit PyCameraSet(std::unique_ptr<CameraSet> set) : set_(std::move(set)) {}

  static PyCameraSet aravis(const std::vector<std::string>& ids, const std::string& netns, std::int64_t max_skew_ns) {
    std::vector<std::unique_ptr<CameraSource>> cameras;
    {
      py::gil_scoped_release release;
      for (const std::string& id : ids) cameras.push_back(std::make_unique<AravisCamera>(id, netns));
    }
    return PyCameraSet(std::make_unique<CameraSet>(std::move(cameras), max_skew_ns));
  }

  static PyCameraSet v4l2(const std::vector<std::string>& paths, std::int64_t max_skew_ns) {
    std::vector<std::unique_ptr<CameraSource>> cameras;
    for (const std::string& path : paths) cameras.push_back(std::make_unique<V4l2Camera>(path));
    return PyCameraSet(std::make_unique<CameraSet>(std::move(cameras), max_skew_ns));
  }

  int size() const { return set_->size(); }

  py::list identities() const {
    py::list out;
    for (int i = 0; i < set_->size(); ++i) out.append(identity_dict(set_->camera(i).identity()));
    return out;
  }

  bool has_trigger_line(int camera, const std::string& line) const {
    const auto* aravis = dynamic_cast<const AravisCamera*>(&set_->camera(camera));
    return aravis != nullptr && aravis->has_trigger_line(line);
  }

  void start(double frame_rate_hz, double exposure_us, const std::string& trigger, const std::string& trigger_line, int buffer_count) {
    AcquisitionSettings s;
    s.frame_rate_hz = frame_rate_hz;
    s.exposure_us = exposure_us;
    s.trigger = trigger_named(trigger);
    s.trigger_line = trigger_line;
    s.buffer_count = buffer_count;
    tiptrack::bindings::as_value_error([&] { s.validate(); });
    py::gil_scoped_release release;
    set_->start(s);
  }

  void stop() {
    py::gil_scoped_release release;
    set_->stop();
  }

  void software_trigger() {
    py::gil_scoped_release release;
    set_->software_trigger();
  }

  py::object read_frame_set(double timeout_s) {
    const auto timeout = seconds_to_ns(timeout_s, "timeout_s");
    bool got = false;
    {
      py::gil_scoped_release release;
      got = set_->read_frame_set(timeout, &frames_);
    }
    if (!got) return py::none();
    const auto n = static_cast<py::ssize_t>(frames_.frames.size());
    const int width = frames_.frames[0].width, height = frames_.frames[0].height;
    for (const CameraFrame& f : frames_.frames)
      if (f.width != width || f.height != height) throw py::value_error("frame set of cameras with different image sizes");
    py::array_t<std::uint8_t> images({n, static_cast<py::ssize_t>(height), static_cast<py::ssize_t>(width)});
    py::array_t<std::int64_t> t_ns(n);
    py::array_t<std::uint64_t> frame_id(n);
    const std::size_t bytes = static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
    for (py::ssize_t i = 0; i < n; ++i) {
      const CameraFrame& f = frames_.frames[static_cast<std::size_t>(i)];
      std::memcpy(images.mutable_data(i, 0, 0), f.pixels.data(), bytes);
      t_ns.mutable_data()[i] = f.t_ns;
      frame_id.mutable_data()[i] = f.frame_id;
    }
    py::dict d;
    d["images"] = images;
    d["t_ns"] = t_ns;
    d["frame_id"] = frame_id;
    d["skew_ns"] = frames_.skew_ns;
    return std::move(d);
  }

  py::dict counters() const {
    py::list cameras;
    for (const CameraCounters& c : set_->camera_counters()) cameras.append(camera_counters_dict(c));
    const AssemblerCounters& s = set_->set_counters();
    py::dict d;
    d["cameras"] = cameras;
    d["frame_sets"] = s.frame_sets;
    d["refused_for_skew"] = s.refused_for_skew;
    d["discarded_frames"] = s.discarded_frames;
    d["overflowed"] = s.overflowed;
    return d;
  }

  bool acquiring() const { return set_->acquiring(); }

 private:
  std::unique_ptr<CameraSet> set_;
  FrameSet frames_;
};

py::list list_aravis_devices(const std::string& netns) {
  std::vector<DiscoveredCamera> devices;
  {
    py::gil_scoped_release release;
    devices = discover_aravis_cameras(netns);
  }
  py::list out;
  for (const DiscoveredCamera& d : devices) {
    py::dict item;
    item["id"] = d.id;
    item["physical_id"] = d.physical_id;
    item["address"] = d.address;
    item["vendor"] = d.vendor;
    item["model"] = d.model;
    item["serial_number"] = d.serial_number;
    item["protocol"] = d.protocol;
    out.append(item);
  }
  return out;
}

/// An emulated GigE camera that can be stopped deterministically from Python (stop() or the context exit).
struct GigeServer {
  std::unique_ptr<EmulatedGigeCamera> camera;
  EmulatedGigeCamera& get() {
    if (!camera) throw py::value_error("the emulated camera is stopped");
    return *camera;
  }
  void stop() {
    py::gil_scoped_release release;
    camera.reset();
  }
};

CameraPacing pacing_named(const std::string& name) {
  if (name == "world") return CameraPacing::kWorld;
  if (name == "wall") return CameraPacing::kWall;
  throw py::value_error("pacing must be 'world' or 'wall' (got '" + name + "')");
}

const char* pacing_name(CameraPacing pacing) { return pacing == CameraPacing::kWorld ? "world" : "wall"; }

const char* trigger_name(CameraTrigger trigger) {
  switch (trigger) {
    case CameraTrigger::kFreeRun: return "free_run";
    case CameraTrigger::kSoftware: return "software";
    case CameraTrigger::kOther: break;
  }
  return "other";
}

py::dict feed_counters_dict(const FeedCounters& c) {
  py::dict d;
  d["published"] = c.published;
  d["emitted"] = c.emitted;
  d["overruns"] = c.overruns;
  d["stalls"] = c.stalls;
  d["fault_dropped"] = c.fault_dropped;
  d["fault_lossy"] = c.fault_lossy;
  d["discarded"] = c.discarded;
  return d;
}

}  // namespace

void bind_devices_cameras(py::module_& m) {
  static py::exception<CameraError> camera_error(m, "CameraError", PyExc_RuntimeError);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const CameraError& e) {
      const py::tuple args = py::make_tuple(to_string(e.kind()), e.device(), std::string(e.what()), e.code());
      PyErr_SetObject(camera_error.ptr(), args.ptr());
    }
  });

  py::class_<PyCameraSet>(m, "CameraSet", "N cameras acquired into frame sets with a skew bound (devices/camera_set.hpp).")
      .def_static("aravis", &PyCameraSet::aravis, py::arg("ids"), py::arg("netns") = "", py::arg("max_skew_ns") = 1'000'000,
                  "Opens Aravis cameras by IP address or device id ('fake:<serial>': the in-process fake), inside the "
                  "network namespace at `netns` if given.")
      .def_static("v4l2", &PyCameraSet::v4l2, py::arg("paths"), py::arg("max_skew_ns") = 1'000'000, "Opens /dev/videoN nodes.")
      .def("__len__", &PyCameraSet::size)
      .def("identities", &PyCameraSet::identities)
      .def("has_trigger_line", &PyCameraSet::has_trigger_line, py::arg("camera"), py::arg("line"))
      .def("start", &PyCameraSet::start, py::arg("frame_rate_hz") = 20.0, py::arg("exposure_us") = 5000.0,
           py::arg("trigger") = "free_run", py::arg("trigger_line") = "Line0", py::arg("buffer_count") = 8)
      .def("stop", &PyCameraSet::stop)
      .def("software_trigger", &PyCameraSet::software_trigger)
      .def("read_frame_set", &PyCameraSet::read_frame_set, py::arg("timeout_s"),
           "The next frame set as {images (N,H,W) uint8, t_ns (N,), frame_id (N,), skew_ns}, or None on timeout.")
      .def("counters", &PyCameraSet::counters)
      .def_property_readonly("acquiring", &PyCameraSet::acquiring);

  m.def("list_aravis_devices", &list_aravis_devices, py::arg("netns") = "",
        "Aravis' device discovery (all interfaces), run inside the network namespace at `netns` if given.");

  py::class_<EmulatedCameraFeed, std::shared_ptr<EmulatedCameraFeed>>(
      m, "EmulatedCameraFeed", "Frames an emulated camera emits, with its faults (devices/emulated_camera_feed.hpp).")
      .def(py::init([](int width, int height, std::size_t queue_depth) {
             return tiptrack::bindings::as_value_error([&] { return std::make_shared<EmulatedCameraFeed>(width, height, queue_depth); });
           }),
           py::arg("width"), py::arg("height"), py::arg("queue_depth") = 4)
      .def_property_readonly("width", &EmulatedCameraFeed::width)
      .def_property_readonly("height", &EmulatedCameraFeed::height)
      .def(
          "publish",
          [](EmulatedCameraFeed& feed, std::int64_t t_ns, const py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast>& image) {
            if (image.ndim() != 2 || image.shape(0) != feed.height() || image.shape(1) != feed.width())
              throw py::value_error("image must have shape (" + std::to_string(feed.height()) + ", " + std::to_string(feed.width()) + ")");
            py::gil_scoped_release release;
            feed.publish(t_ns, image.data(), static_cast<std::size_t>(feed.width()));
          },
          py::arg("t_ns"), py::arg("image"))
      .def("drop_frames", [](EmulatedCameraFeed& f, int n) { tiptrack::bindings::as_value_error([&] { f.drop_frames(n); }); }, py::arg("count"))
      .def("lose_packets", [](EmulatedCameraFeed& f, double r, int n) { tiptrack::bindings::as_value_error([&] { f.lose_packets(r, n); }); },
           py::arg("ratio"), py::arg("frames"))
      .def("clear_faults", &EmulatedCameraFeed::clear_faults)
      .def_property_readonly("queued", &EmulatedCameraFeed::queued, "Frames published and not yet sent.")
      .def("discard_queued", &EmulatedCameraFeed::discard_queued,
           "Discards the frames not yet sent (a camera whose acquisition stopped).")
      .def("close", &EmulatedCameraFeed::close)
      .def("counters", [](const EmulatedCameraFeed& f) { return feed_counters_dict(f.counters()); });

  py::class_<GigeServer>(m, "EmulatedGigeCamera",
                         "Aravis' GigE Vision fake camera serving a feed on one address (devices/emulated_gige_camera.hpp).")
      .def(py::init([](const std::string& address, const std::string& serial, std::shared_ptr<EmulatedCameraFeed> feed,
                       const std::string& netns, double stall_wait_s, const std::string& pacing) {
             const auto wait = seconds_to_ns(stall_wait_s, "stall_wait_s");
             const CameraPacing paced = pacing_named(pacing);
             return tiptrack::bindings::as_value_error([&] {
               py::gil_scoped_release release;
               return GigeServer{std::make_unique<EmulatedGigeCamera>(address, serial, std::move(feed), netns, wait, paced)};
             });
           }),
           py::arg("address"), py::arg("serial_number"), py::arg("feed"), py::arg("netns") = "", py::arg("stall_wait_s") = 0.15,
           py::arg("pacing") = "world",
           "pacing: 'world' (the stream loop comes round every 1 ms, the feed paces the frames) or 'wall' (at the "
           "host's rate in wall time).")
      .def_property_readonly("address", [](GigeServer& s) { return s.get().address(); })
      .def_property_readonly("serial_number", [](GigeServer& s) { return s.get().serial_number(); })
      .def_property_readonly("running", [](const GigeServer& s) { return static_cast<bool>(s.camera); })
      .def_property_readonly("frame_rate_hz", [](GigeServer& s) { return s.get().frame_rate_hz(); },
                             "The frame rate the host configured (AcquisitionFrameRate), Hz; 0 if unset.")
      .def_property_readonly("acquiring", [](GigeServer& s) { return s.get().acquiring(); },
                             "Whether the host has started the acquisition.")
      .def_property_readonly("trigger", [](GigeServer& s) { return trigger_name(s.get().trigger()); },
                             "The host's trigger: 'free_run', 'software' or 'other' (a hardware line).")
      .def_property(
          "pacing", [](GigeServer& s) { return pacing_name(s.get().pacing()); },
          [](GigeServer& s, const std::string& pacing) { s.get().set_pacing(pacing_named(pacing)); },
          "'world' or 'wall' (devices/emulated_gige_camera.hpp, Pacing); a change applies on the stream loop's next round.")
      .def_property_readonly("stream_period_us", [](GigeServer& s) { return s.get().stream_period_us(); },
                             "The fake camera's own frame-period register (µs), which paces its stream loop in wall time.")
      .def(
          "sync",
          [](GigeServer& s) {
            const HostCameraSetting setting = s.get().sync();
            return py::make_tuple(setting.frame_rate_hz, setting.acquiring, trigger_name(setting.trigger));
          },
          "The world's read each step: (frame_rate_hz, acquiring, trigger); notices a new acquisition and keeps the "
          "stream loop's period in step with the pacing.")
      .def("take_software_trigger", [](GigeServer& s) { return s.get().take_software_trigger(); },
           "True once for each host TriggerSoftware: the world exposes the camera's frame now.")
      .def("send_triggered_frame", [](GigeServer& s) { s.get().send_triggered_frame(); },
           "Has the fake camera send the frame just published for a software trigger.")
      .def("stop", &GigeServer::stop, "Stops serving (joins the fake camera's thread); idempotent.");

  m.def("register_in_process_feed", &register_in_process_feed, py::arg("serial_number"), py::arg("feed"),
        "The in-process fallback: a host opening 'fake:<serial>' gets this feed's frames.");
  m.def("unregister_in_process_feed", &unregister_in_process_feed, py::arg("serial_number"));
  m.def("in_process_frame_rate_hz", &in_process_frame_rate_hz, py::arg("serial_number"),
        "The frame rate a host configured on the in-process fake camera of this feed; 0 before a host attaches.");
  m.def("in_process_acquiring", &in_process_acquiring, py::arg("serial_number"),
        "Whether a host acquires from the in-process fake camera of this feed.");
  m.def("in_process_trigger", [](const std::string& serial) { return trigger_name(in_process_trigger(serial)); },
        py::arg("serial_number"), "The trigger a host configured on the in-process fake camera of this feed.");
  m.def("in_process_take_software_trigger", &in_process_take_software_trigger, py::arg("serial_number"),
        "True once for each TriggerSoftware a host wrote to the in-process fake camera of this feed.");
}
