// tiptrack._core renderer and marker-detection bindings (render_*.hpp, detect_*.hpp).
// Images cross the boundary as 2-D uint8 numpy arrays (H, W) (sets: (N, H, W), sequences: (F, N, H, W)); poses as
// 4×4 homogeneous matrices (metres); pixels as (..., 2) arrays in OpenCV's convention (origin at the centre of
// the top-left pixel); windows as (x, y, width, height). Loops over frames, cameras and images run without the
// GIL. Bad inputs raise ValueError naming the argument.
#include "tiptrack/sim/trajectory.hpp"
#include "tiptrack/vision/camera_rig.hpp"
#include "tiptrack/vision/detect_frame_set.hpp"
#include "tiptrack/vision/render_frame.hpp"
#include "tiptrack/vision/render_thesis_scenario.hpp"
#include "tiptrack/vision/render_tool_motion.hpp"

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <string>
#include <vector>

namespace py = pybind11;
using namespace tiptrack;
using namespace tiptrack::vision;

namespace {

using Bytes = py::array_t<std::uint8_t, py::array::c_style>;
using Points2 = Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

Eigen::Isometry3d pose_from(const Eigen::Matrix4d& m, const char* what) {
  if (!m.allFinite() || !m.row(3).isApprox(Eigen::RowVector4d(0, 0, 0, 1)))
    throw py::value_error(std::string(what) + " must be a finite 4x4 pose with last row [0, 0, 0, 1]");
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = m.topLeftCorner<3, 3>();
  t.translation() = m.topRightCorner<3, 1>();
  if (!(t.linear().transpose() * t.linear()).isIdentity(1e-9) || t.linear().determinant() < 0)
    throw py::value_error(std::string(what) + " rotation is not a proper orthonormal matrix");
  return t;
}

/// A view of a 2-D uint8 numpy array as a cv::Mat (no copy; the array must outlive the Mat).
cv::Mat image_view(const py::array& array, const char* what) {
  if (array.ndim() != 2 || !py::dtype::of<std::uint8_t>().is(array.dtype()))
    throw py::value_error(std::string(what) + " must be a 2-D uint8 array (got " + std::to_string(array.ndim()) +
                          "-D " + std::string(py::str(array.dtype())) + ")");
  if (array.strides(1) != 1) throw py::value_error(std::string(what) + " rows must be contiguous");
  if (array.shape(0) < 1 || array.shape(1) < 1) throw py::value_error(std::string(what) + " must not be empty");
  return cv::Mat(static_cast<int>(array.shape(0)), static_cast<int>(array.shape(1)), CV_8UC1,
                 const_cast<void*>(array.data()), static_cast<std::size_t>(array.strides(0)));
}

/// Views of the images of a (N, H, W) uint8 array, or of a list of 2-D uint8 arrays.
std::vector<cv::Mat> image_views(const py::object& images, const char* what, std::vector<py::array>* keep) {
  std::vector<cv::Mat> out;
  if (py::isinstance<py::array>(images) && py::array(images).ndim() == 3) {
    const py::array a = images;
    if (!py::dtype::of<std::uint8_t>().is(a.dtype())) throw py::value_error(std::string(what) + " must be uint8");
    const py::array c = py::array::ensure(a, py::array::c_style);
    keep->push_back(c);
    for (py::ssize_t i = 0; i < c.shape(0); ++i)
      out.emplace_back(static_cast<int>(c.shape(1)), static_cast<int>(c.shape(2)), CV_8UC1,
                       const_cast<std::uint8_t*>(static_cast<const std::uint8_t*>(c.data()) + i * c.strides(0)),
                       static_cast<std::size_t>(c.strides(1)));
    return out;
  }
  if (!py::isinstance<py::sequence>(images)) throw py::value_error(std::string(what) + " must be a (N, H, W) uint8 array or a list of 2-D uint8 arrays");
  for (const py::handle item : py::sequence(images)) {
    const py::array a = py::array::ensure(item);
    if (!a) throw py::value_error(std::string(what) + " items must be 2-D uint8 arrays");
    keep->push_back(a);
    out.push_back(image_view(a, what));
  }
  return out;
}

cv::Rect window_from(const std::array<int, 4>& w) {
  if (w[2] <= 0 || w[3] <= 0) throw py::value_error("window must be (x, y, width, height) with width, height > 0");
  return cv::Rect(w[0], w[1], w[2], w[3]);
}

py::tuple rect_tuple(const cv::Rect& r) { return py::make_tuple(r.x, r.y, r.width, r.height); }

/// Sets the options of `object` (a bound options struct) from keyword arguments; unknown names raise
/// ValueError naming them.
template <class T>
T options_from_kwargs(const py::kwargs& kwargs, const char* kind) {
  T options;
  py::object handle = py::cast(&options, py::return_value_policy::reference);
  for (const auto& item : kwargs) {
    const std::string key = py::str(item.first);
    if (key.rfind("_", 0) == 0 || !py::hasattr(handle, key.c_str()))
      throw py::value_error(std::string("unknown ") + kind + " option '" + key + "'");
    handle.attr(key.c_str()) = item.second;
  }
  options.validate();
  return options;
}

py::array_t<std::uint8_t> image_array(const cv::Mat& image) {
  py::array_t<std::uint8_t> out({image.rows, image.cols});
  for (int v = 0; v < image.rows; ++v) std::memcpy(out.mutable_data(v, 0), image.ptr(v), static_cast<std::size_t>(image.cols));
  return out;
}

py::dict truth_dict(const RenderTruth& t) {
  py::list markers;
  for (const MarkerTruth& m : t.markers) {
    py::dict d;
    d["pixel"] = m.pixel;
    Eigen::Matrix2d fields;
    fields.row(0) = m.field_pixel[0].transpose();
    fields.row(1) = m.field_pixel[1].transpose();
    d["field_pixel"] = fields;
    d["depth_m"] = m.depth_m;
    d["radius_px"] = m.radius_px;
    d["in_front"] = m.in_front;
    d["in_image"] = m.in_image;
    d["visible_fraction"] = m.visible_fraction;
    d["roi"] = rect_tuple(m.roi);
    markers.append(d);
  }
  py::dict d;
  d["t_s"] = t.t_s;
  d["markers"] = markers;
  Points2 corners(static_cast<Eigen::Index>(t.board_corners.size()), 2);
  for (std::size_t k = 0; k < t.board_corners.size(); ++k) corners.row(static_cast<Eigen::Index>(k)) = t.board_corners[k].transpose();
  d["board_corners"] = corners;
  std::vector<bool> in_image(t.board_corner_in_image.begin(), t.board_corner_in_image.end());
  d["board_corner_in_image"] = py::array(py::cast(in_image)).attr("astype")("bool");
  return d;
}

py::dict detection_dict(const MarkerDetection& r) {
  py::dict d;
  d["found"] = r.found();
  d["status"] = to_string(r.status);
  d["pixel"] = r.pixel;
  d["covariance"] = r.covariance;
  d["second_moments"] = r.second_moments;
  d["flux_dn"] = r.flux_dn;
  d["peak_dn"] = r.peak_dn;
  d["background_dn"] = r.background_dn;
  d["noise_dn"] = r.noise_dn;
  d["snr"] = r.snr;
  d["asymmetry_px"] = r.asymmetry;
  d["pixel_count"] = r.pixel_count;
  d["aperture_px"] = r.aperture_px;
  d["threshold"] = r.threshold;
  d["window"] = rect_tuple(r.window);
  d["acquired"] = r.acquired;
  return d;
}

std::vector<std::string> status_names() {
  std::vector<std::string> names;
  for (int s = 0; s <= static_cast<int>(DetectionStatus::kClutter); ++s) names.emplace_back(to_string(static_cast<DetectionStatus>(s)));
  return names;
}

/// Arrays of results: pixel (..., 2), found (...), status code (...) (index into detection_status_names()),
/// covariance (..., 2, 2), flux (...).
struct ResultArrays {
  py::array_t<double> pixel, covariance, flux;
  py::array_t<bool> found;
  py::array_t<std::int8_t> status;
  explicit ResultArrays(std::vector<py::ssize_t> shape) {
    std::vector<py::ssize_t> p = shape, c = shape;
    p.push_back(2);
    c.push_back(2);
    c.push_back(2);
    pixel = py::array_t<double>(p);
    covariance = py::array_t<double>(c);
    flux = py::array_t<double>(shape);
    found = py::array_t<bool>(shape);
    status = py::array_t<std::int8_t>(shape);
  }
  void set(py::ssize_t flat, const MarkerDetection& d) {
    pixel.mutable_data()[2 * flat] = d.pixel.x();
    pixel.mutable_data()[2 * flat + 1] = d.pixel.y();
    for (int k = 0; k < 4; ++k) covariance.mutable_data()[4 * flat + k] = d.covariance(k / 2, k % 2);
    flux.mutable_data()[flat] = d.flux_dn;
    found.mutable_data()[flat] = d.found();
    status.mutable_data()[flat] = static_cast<std::int8_t>(d.status);
  }
  py::dict dict() const {
    py::dict d;
    d["pixel"] = pixel;
    d["covariance"] = covariance;
    d["flux_dn"] = flux;
    d["found"] = found;
    d["status"] = status;
    return d;
  }
};

DetectorKind detector_named(const std::string& name) {
  if (name == "subpixel") return DetectorKind::kSubpixel;
  if (name == "thesis") return DetectorKind::kThesis;
  throw py::value_error("detector must be 'subpixel' or 'thesis' (got '" + name + "')");
}

std::vector<SphereMarker> markers_from(const py::object& markers) {
  if (markers.is_none()) return ToolModel::ir_pen().markers;
  std::vector<SphereMarker> out;
  for (const py::handle item : py::sequence(markers)) {
    const py::dict d = py::cast<py::dict>(item);
    SphereMarker m;
    m.name = d.contains("name") ? py::cast<std::string>(d["name"]) : "marker" + std::to_string(out.size());
    if (!d.contains("centre_tool")) throw py::value_error("markers: each marker needs 'centre_tool' (3,)");
    m.centre_tool = py::cast<Vec3>(d["centre_tool"]);
    if (d.contains("radius_m")) m.radius_m = py::cast<double>(d["radius_m"]);
    if (d.contains("radiance_dn")) m.radiance_dn = py::cast<double>(d["radiance_dn"]);
    if (!m.centre_tool.allFinite() || !(m.radius_m > 0)) throw py::value_error("markers: centre_tool must be finite and radius_m > 0");
    out.push_back(m);
  }
  return out;
}

void check_rig_images(const CameraRig& rig) {
  if (rig.size() == 0) throw py::value_error("rig has no cameras");
}

/// One detection in a window, for either detector (SubpixelDetector, ThesisDetector); GIL released.
template <class Detector>
py::dict detect_in_window(Detector& detector, const py::array& image, std::array<int, 4> window) {
  const cv::Mat view = image_view(image, "image");
  const cv::Rect rect = window_from(window);
  MarkerDetection result;
  {
    py::gil_scoped_release release;
    result = detector.detect(view, rect);
  }
  return detection_dict(result);
}

/// One detection per image, image i in window i ((F, 4) of x, y, width, height); windows validated first.
template <class Detector>
py::dict detect_in_windows(Detector& detector, const py::object& images,
                           const py::array_t<int, py::array::c_style | py::array::forcecast>& windows) {
  std::vector<py::array> keep;
  const std::vector<cv::Mat> views = image_views(images, "images", &keep);
  if (windows.ndim() != 2 || windows.shape(1) != 4 || static_cast<std::size_t>(windows.shape(0)) != views.size())
    throw py::value_error("windows must have shape (len(images), 4)");
  const int* w = windows.data();
  std::vector<cv::Rect> rects;
  rects.reserve(views.size());
  for (std::size_t i = 0; i < views.size(); ++i) rects.push_back(window_from({w[4 * i], w[4 * i + 1], w[4 * i + 2], w[4 * i + 3]}));
  ResultArrays out({static_cast<py::ssize_t>(views.size())});
  {
    py::gil_scoped_release release;
    for (std::size_t i = 0; i < views.size(); ++i) out.set(static_cast<py::ssize_t>(i), detector.detect(views[i], rects[i]));
  }
  return out.dict();
}

}  // namespace

void bind_render_detect(py::module_& m) {
  // ---- rendering -------------------------------------------------------------------------------------------
  py::class_<RenderOptions>(m, "RenderOptions",
                            "Synthetic renderer options (render_frame.hpp): RenderOptions(**fields); exposure in s, "
                            "noise in DN, g in electrons/DN.")
      .def(py::init([](const py::kwargs& kw) { return options_from_kwargs<RenderOptions>(kw, "render"); }))
      .def_property("exposure_s", [](const RenderOptions& o) { return o.exposure.exposure_s; }, [](RenderOptions& o, double v) { o.exposure.exposure_s = v; })
      .def_property("subframes", [](const RenderOptions& o) { return o.exposure.subframes; }, [](RenderOptions& o, int v) { o.exposure.subframes = v; })
      .def_property("interlaced", [](const RenderOptions& o) { return o.exposure.interlaced; }, [](RenderOptions& o, bool v) { o.exposure.interlaced = v; })
      .def_property("field_period_s", [](const RenderOptions& o) { return o.exposure.field_period_s; }, [](RenderOptions& o, double v) { o.exposure.field_period_s = v; })
      .def_property("defocus_sigma_px", [](const RenderOptions& o) { return o.sensor.defocus_sigma_px; }, [](RenderOptions& o, double v) { o.sensor.defocus_sigma_px = v; })
      .def_property("electrons_per_dn", [](const RenderOptions& o) { return o.sensor.electrons_per_dn; }, [](RenderOptions& o, double v) { o.sensor.electrons_per_dn = v; })
      .def_property("read_noise_dn", [](const RenderOptions& o) { return o.sensor.read_noise_dn; }, [](RenderOptions& o, double v) { o.sensor.read_noise_dn = v; })
      .def_property("noise", [](const RenderOptions& o) { return o.sensor.noise; }, [](RenderOptions& o, bool v) { o.sensor.noise = v; })
      .def_readwrite("marker_supersampling", &RenderOptions::marker_supersampling)
      .def_readwrite("board_supersampling", &RenderOptions::board_supersampling)
      .def_readwrite("seed", &RenderOptions::seed)
      .def_readwrite("noise_outside_rois", &RenderOptions::noise_outside_rois)
      .def_readwrite("roi_noise_margin_px", &RenderOptions::roi_noise_margin_px);

  py::class_<RenderScene>(m, "RenderScene",
                          "What the renderer draws: background, optional checkerboard, the tool's sphere markers "
                          "(default: the IR pen, tip first) and image occluders.")
      .def(py::init([](double background_dn, const py::object& markers) {
             if (!std::isfinite(background_dn)) throw py::value_error("background_dn must be finite");
             RenderScene s;
             s.background_dn = background_dn;
             s.tool.markers = markers_from(markers);
             return s;
           }),
           py::arg("background_dn") = 20.0, py::arg("markers") = py::none(),
           "markers: list of dicts {name, centre_tool (3,) m in the tool frame, radius_m, radiance_dn}; None = the "
           "default pen (tip sphere 4 mm 220 DN at the origin, shaft sphere 5 mm 50 DN at z = 120 mm).")
      .def_readwrite("background_dn", &RenderScene::background_dn)
      .def_property_readonly("markers", [](const RenderScene& s) {
        py::list out;
        for (const SphereMarker& mk : s.tool.markers) {
          py::dict d;
          d["name"] = mk.name;
          d["centre_tool"] = mk.centre_tool;
          d["radius_m"] = mk.radius_m;
          d["radiance_dn"] = mk.radiance_dn;
          out.append(d);
        }
        return out;
      })
      .def_property_readonly("has_tool", [](const RenderScene& s) { return static_cast<bool>(s.T_world_tool); })
      .def(
          "set_tool_pose",
          [](RenderScene& s, const Eigen::Matrix4d& T_world_tool, const Vec3& velocity, const Vec3& angular_velocity, double t0) {
            if (!std::isfinite(t0)) throw py::value_error("t0 must be finite");
            if (!velocity.allFinite()) throw py::value_error("velocity must be finite");
            if (!angular_velocity.allFinite()) throw py::value_error("angular_velocity must be finite");
            s.T_world_tool = constant_twist_motion(pose_from(T_world_tool, "T_world_tool"), t0, velocity, angular_velocity);
          },
          py::arg("T_world_tool"), py::arg("velocity") = Vec3::Zero(), py::arg("angular_velocity") = Vec3::Zero(),
          py::arg("t0") = 0.0,
          "Tool pose at t0 (tool → world; origin at the tip, +z up the shaft) moving with a constant world velocity "
          "(m/s) and angular velocity about the tip (rad/s): motion blur over the exposure.")
      .def(
          "set_tool_trajectory",
          [](RenderScene& s, std::shared_ptr<sim::Trajectory> trajectory, const Eigen::Matrix4d& T_world_nav) {
            if (!trajectory) throw py::value_error("trajectory must not be None");
            s.T_world_tool = trajectory_motion(std::move(trajectory), pose_from(T_world_nav, "T_world_nav"));
          },
          py::arg("trajectory"), py::arg("T_world_nav"),
          "Tool carried by a core/sim trajectory (tip kinematics in NED nav); T_world_nav = inverse of the rig's "
          "T_nav_world.")
      .def("clear_tool", [](RenderScene& s) { s.T_world_tool = nullptr; })
      .def(
          "add_occluder",
          [](RenderScene& s, const Points2& polygon, double radiance_dn) {
            if (polygon.rows() < 3 || !polygon.allFinite()) throw py::value_error("polygon must be a finite (N >= 3, 2) array of pixels");
            ImageOccluder o;
            for (Eigen::Index i = 0; i < polygon.rows(); ++i) o.polygon.push_back(polygon.row(i).transpose());
            o.radiance_dn = radiance_dn;
            s.occluders.push_back(o);
          },
          py::arg("polygon"), py::arg("radiance_dn") = 10.0, "Image polygon (px) in front of everything.")
      .def("clear_occluders", [](RenderScene& s) { s.occluders.clear(); })
      .def(
          "set_board",
          [](RenderScene& s, std::array<int, 2> squares, double square_m, const Eigen::Matrix4d& T_world_board,
             double dark_dn, double light_dn, double border_m) {
            CheckerboardTarget b;
            b.squares_cols = squares[0];
            b.squares_rows = squares[1];
            b.square_m = square_m;
            b.T_world_board = pose_from(T_world_board, "T_world_board");
            b.dark_dn = dark_dn;
            b.light_dn = light_dn;
            b.border_m = border_m;
            b.validate();
            s.board = b;
          },
          py::arg("squares") = std::array<int, 2>{9, 8}, py::arg("square_m") = 0.05,
          py::arg("T_world_board") = Eigen::Matrix4d::Identity(), py::arg("dark_dn") = 30.0, py::arg("light_dn") = 200.0,
          py::arg("border_m") = CheckerboardTarget{}.border_m,
          "Checkerboard of (cols, rows) squares (thesis §3.3.2: 9 × 8 of 50 mm) in the board plane z = 0, with a light "
          "border of border_m (render_scene.hpp).")
      .def("clear_board", [](RenderScene& s) { s.board.reset(); });

  py::class_<FrameRenderer>(m, "FrameRenderer", "Renders 8-bit frames of a RenderScene with ground truth (render_frame.hpp).")
      .def(py::init([](const RenderOptions& o) { return FrameRenderer(o); }), py::arg("options") = RenderOptions{})
      .def_property_readonly("options", &FrameRenderer::options)
      .def(
          "render",
          [](FrameRenderer& r, const CameraModel& camera, const Eigen::Matrix4d& T_world_cam, const RenderScene& scene,
             double t, std::uint64_t frame_index, int camera_index) {
            if (!std::isfinite(t)) throw py::value_error("t must be finite");
            const Eigen::Isometry3d pose = pose_from(T_world_cam, "T_world_cam");
            cv::Mat image;
            RenderTruth truth;
            {
              py::gil_scoped_release release;
              truth = r.render(camera, pose, scene, t, frame_index, camera_index, image);
            }
            return py::make_tuple(image_array(image), truth_dict(truth));
          },
          py::arg("camera"), py::arg("T_world_cam"), py::arg("scene"), py::arg("t"), py::arg("frame_index") = 0,
          py::arg("camera_index") = 0, "(image (H, W) uint8, truth dict) of the scene at frame time t (mid-exposure).")
      .def(
          "render_rig",
          [](FrameRenderer& r, const CameraRig& rig, const RenderScene& scene, double t, std::uint64_t frame_index) {
            check_rig_images(rig);
            if (!std::isfinite(t)) throw py::value_error("t must be finite");
            std::vector<cv::Mat> images(rig.size());
            std::vector<RenderTruth> truths(rig.size());
            {
              py::gil_scoped_release release;
              for (std::size_t c = 0; c < rig.size(); ++c)
                truths[c] = r.render(rig.camera(c).model, rig.camera(c).T_world_cam, scene, t, frame_index, static_cast<int>(c), images[c]);
            }
            py::list out_images, out_truths;
            for (std::size_t c = 0; c < rig.size(); ++c) {
              out_images.append(image_array(images[c]));
              out_truths.append(truth_dict(truths[c]));
            }
            return py::make_tuple(out_images, out_truths);
          },
          py::arg("rig"), py::arg("scene"), py::arg("t"), py::arg("frame_index") = 0,
          "([image per camera], [truth per camera]); camera index = rig index (noise stream).")
      .def(
          "render_sequence",
          [](FrameRenderer& r, const CameraRig& rig, const RenderScene& scene, const std::vector<double>& times,
             std::uint64_t first_frame_index) {
            check_rig_images(rig);
            if (times.empty()) throw py::value_error("times must not be empty");
            for (double t : times)
              if (!std::isfinite(t)) throw py::value_error("times must be finite");
            const int width = rig.camera(0).model.intrinsics().width, height = rig.camera(0).model.intrinsics().height;
            for (const RigCamera& c : rig.cameras())
              if (c.model.intrinsics().width != width || c.model.intrinsics().height != height)
                throw py::value_error("render_sequence needs cameras of one image size (use render_rig)");
            const py::ssize_t F = static_cast<py::ssize_t>(times.size()), N = static_cast<py::ssize_t>(rig.size()),
                              M = static_cast<py::ssize_t>(scene.T_world_tool ? scene.tool.markers.size() : 0);
            py::array_t<std::uint8_t> images({F, N, static_cast<py::ssize_t>(height), static_cast<py::ssize_t>(width)});
            py::array_t<double> pixels({F, N, M, py::ssize_t{2}}), visible({F, N, M});
            py::array_t<bool> in_image({F, N, M});
            std::uint8_t* out = images.mutable_data();
            double* px = pixels.mutable_data();
            double* vis = visible.mutable_data();
            bool* inside = in_image.mutable_data();
            {
              py::gil_scoped_release release;
              cv::Mat image;
              for (py::ssize_t f = 0; f < F; ++f) {
                for (py::ssize_t c = 0; c < N; ++c) {
                  const RigCamera& cam = rig.camera(static_cast<std::size_t>(c));
                  const RenderTruth& t = r.render(cam.model, cam.T_world_cam, scene, times[static_cast<std::size_t>(f)],
                                                  first_frame_index + static_cast<std::uint64_t>(f), static_cast<int>(c), image);
                  std::uint8_t* dst = out + (f * N + c) * height * width;
                  for (int v = 0; v < height; ++v) std::memcpy(dst + v * width, image.ptr(v), static_cast<std::size_t>(width));
                  for (py::ssize_t k = 0; k < M; ++k) {
                    const py::ssize_t i = (f * N + c) * M + k;
                    px[2 * i] = t.markers[static_cast<std::size_t>(k)].pixel.x();
                    px[2 * i + 1] = t.markers[static_cast<std::size_t>(k)].pixel.y();
                    vis[i] = t.markers[static_cast<std::size_t>(k)].visible_fraction;
                    inside[i] = t.markers[static_cast<std::size_t>(k)].in_image;
                  }
                }
              }
            }
            py::dict truth;
            truth["pixel"] = pixels;
            truth["visible_fraction"] = visible;
            truth["in_image"] = in_image;
            return py::make_tuple(images, truth);
          },
          py::arg("rig"), py::arg("scene"), py::arg("times"), py::arg("first_frame_index") = 0,
          "(images (F, N, H, W) uint8, truth {pixel (F, N, M, 2), visible_fraction, in_image (F, N, M)}): frame f "
          "at times[f] with frame index first_frame_index + f.");

  py::class_<DetectionScenario>(m, "DetectionScenario",
                                "The thesis rig watching the default pen on a trajectory (render_thesis_scenario.hpp).")
      .def_readonly("rig", &DetectionScenario::rig)
      .def_readonly("scene", &DetectionScenario::scene)
      .def_readonly("render_options", &DetectionScenario::render)
      .def_readonly("frame_period_s", &DetectionScenario::frame_period_s)
      .def("frame_time", &DetectionScenario::frame_time, py::arg("frame"))
      .def("tip_speed", &DetectionScenario::tip_speed, py::arg("t"), "m/s");
  m.def(
      "thesis_detection_scenario",
      [](std::uint64_t seed, const std::string& trajectory, double frame_rate_hz, double start_s, const RenderOptions& render) {
        DetectionScenarioOptions o;
        o.seed = seed;
        o.trajectory = trajectory;
        o.frame_rate_hz = frame_rate_hz;
        o.start_s = start_s;
        o.render = render;
        return make_thesis_detection_scenario(o);
      },
      py::arg("seed") = 1, py::arg("trajectory") = "hand-3d", py::arg("frame_rate_hz") = 20.0, py::arg("start_s") = 0.0,
      py::arg("render") = RenderOptions{}, "Detection scenario: thesis rig, default pen on the trajectory, 20 frames/s.");

  // ---- detection -------------------------------------------------------------------------------------------
  m.def("detection_status_names", &status_names, "Names of the status codes returned in result arrays.");

  py::class_<SubpixelDetectorOptions>(m, "SubpixelDetectorOptions", "detect_subpixel.hpp; SubpixelDetectorOptions(**fields).")
      .def(py::init([](const py::kwargs& kw) { return options_from_kwargs<SubpixelDetectorOptions>(kw, "subpixel"); }))
      .def_readwrite("min_snr", &SubpixelDetectorOptions::min_snr)
      .def_readwrite("min_contrast_dn", &SubpixelDetectorOptions::min_contrast_dn)
      .def_readwrite("core_snr", &SubpixelDetectorOptions::core_snr)
      .def_readwrite("aperture_sigmas", &SubpixelDetectorOptions::aperture_sigmas)
      .def_readwrite("aperture_pad_px", &SubpixelDetectorOptions::aperture_pad_px)
      .def_readwrite("max_aperture_px", &SubpixelDetectorOptions::max_aperture_px)
      .def_readwrite("iterations", &SubpixelDetectorOptions::iterations)
      .def_readwrite("electrons_per_dn", &SubpixelDetectorOptions::electrons_per_dn)
      .def_readwrite("interlaced_fields", &SubpixelDetectorOptions::interlaced_fields)
      .def_readwrite("blend_margin_px", &SubpixelDetectorOptions::blend_margin_px)
      .def_readwrite("inner_aperture_fraction", &SubpixelDetectorOptions::inner_aperture_fraction)
      .def_readwrite("asymmetry_limit_px", &SubpixelDetectorOptions::asymmetry_limit_px)
      .def_readwrite("asymmetry_snr", &SubpixelDetectorOptions::asymmetry_snr)
      .def_readwrite("clutter_snr", &SubpixelDetectorOptions::clutter_snr)
      .def_readwrite("max_clutter_pixels", &SubpixelDetectorOptions::max_clutter_pixels)
      .def_readwrite("max_side_step_dn", &SubpixelDetectorOptions::max_side_step_dn)
      .def_readwrite("saddle_snr", &SubpixelDetectorOptions::saddle_snr)
      .def_readwrite("saddle_fraction", &SubpixelDetectorOptions::saddle_fraction);

  py::class_<ThesisDetectorOptions>(m, "ThesisDetectorOptions", "detect_thesis.hpp; ThesisDetectorOptions(**fields).")
      .def(py::init([](const py::kwargs& kw) { return options_from_kwargs<ThesisDetectorOptions>(kw, "thesis"); }))
      .def_readwrite("unsharp_lambda", &ThesisDetectorOptions::unsharp_lambda)
      .def_readwrite("saturation_fraction", &ThesisDetectorOptions::saturation_fraction)
      .def_readwrite("initial_threshold_fraction", &ThesisDetectorOptions::initial_threshold_fraction)
      .def_readwrite("threshold_step", &ThesisDetectorOptions::threshold_step)
      .def_readwrite("min_threshold_fraction", &ThesisDetectorOptions::min_threshold_fraction)
      .def_readwrite("min_boundary_pixels", &ThesisDetectorOptions::min_boundary_pixels)
      .def_readwrite("min_gradient_snr", &ThesisDetectorOptions::min_gradient_snr)
      .def_readwrite("boundary_must_enclose_tip", &ThesisDetectorOptions::boundary_must_enclose_tip);

  py::class_<TrackerOptions>(m, "TrackerOptions", "detect_tracker.hpp; TrackerOptions(**fields), detector 'subpixel' | 'thesis'.")
      .def(py::init([](const py::kwargs& kw) { return options_from_kwargs<TrackerOptions>(kw, "tracker"); }))
      .def_property(
          "detector", [](const TrackerOptions& o) { return std::string(o.detector == DetectorKind::kSubpixel ? "subpixel" : "thesis"); },
          [](TrackerOptions& o, const std::string& name) { o.detector = detector_named(name); })
      .def_readwrite("window_px", &TrackerOptions::window_px)
      .def_readwrite("acquisition_rank", &TrackerOptions::acquisition_rank)
      .def_readwrite("flux_drop_fraction", &TrackerOptions::flux_drop_fraction)
      .def_readwrite("peak_gate", &TrackerOptions::peak_gate)
      .def_readwrite("identity_ratio", &TrackerOptions::identity_ratio)
      .def_readwrite("reference_smoothing", &TrackerOptions::reference_smoothing)
      .def_readwrite("identity_smoothing", &TrackerOptions::identity_smoothing)
      .def_readwrite("claim_radius_px", &TrackerOptions::claim_radius_px)
      .def_readwrite("max_gated_frames", &TrackerOptions::max_gated_frames)
      .def_readwrite("subpixel", &TrackerOptions::subpixel)
      .def_readwrite("thesis", &TrackerOptions::thesis);

  py::class_<SubpixelDetector>(m, "SubpixelDetector", "Intensity-weighted centroid with covariance (detect_subpixel.hpp).")
      .def(py::init<const SubpixelDetectorOptions&>(), py::arg("options") = SubpixelDetectorOptions{})
      .def(
          "detect",
          &detect_in_window<SubpixelDetector>,
          py::arg("image"), py::arg("window"), "Detection dict for the marker whose peak is nearest the window centre.")
      .def(
          "detect_batch",
          &detect_in_windows<SubpixelDetector>,
          py::arg("images"), py::arg("windows"), "Arrays over images: pixel (F, 2), found, status, covariance, flux_dn.")
      .def(
          "find_blobs",
          [](SubpixelDetector& d, const py::array& image) {
            const cv::Mat view = image_view(image, "image");
            std::vector<BlobCandidate> blobs;
            {
              py::gil_scoped_release release;
              blobs = d.find_blobs(view);
            }
            py::list out;
            for (const BlobCandidate& b : blobs) {
              py::dict e;
              e["centroid"] = b.centroid;
              e["flux_dn"] = b.flux_dn;
              e["area"] = b.area;
              out.append(e);
            }
            return out;
          },
          py::arg("image"), "Full-frame blob search, largest flux first.");

  py::class_<ThesisDetector>(m, "ThesisDetector", "The thesis pipeline (§3.2, §3.3.4; detect_thesis.hpp).")
      .def(py::init<const ThesisDetectorOptions&>(), py::arg("options") = ThesisDetectorOptions{})
      .def(
          "detect",
          &detect_in_window<ThesisDetector>,
          py::arg("image"), py::arg("window"))
      .def(
          "detect_batch",
          &detect_in_windows<ThesisDetector>,
          py::arg("images"), py::arg("windows"));

  py::class_<MarkerTracker>(m, "MarkerTracker", "ROI tracking of one marker in one camera (detect_tracker.hpp).")
      .def(py::init<const TrackerOptions&>(), py::arg("options") = TrackerOptions{})
      .def("start", [](MarkerTracker& t, const Vec2& pixel) { t.start(pixel); }, py::arg("pixel"),
           "Known start pixel (NaN: search the next frame).")
      .def("reset", &MarkerTracker::reset)
      .def_property_readonly("tracking", &MarkerTracker::tracking)
      .def_property_readonly("reference_brightness", &MarkerTracker::reference_brightness)
      .def(
          "track",
          [](MarkerTracker& t, const py::array& image) {
            const cv::Mat view = image_view(image, "image");
            MarkerDetection r;
            {
              py::gil_scoped_release release;
              r = t.track(view);
            }
            return detection_dict(r);
          },
          py::arg("image"));

  m.def(
      "ranked_marker_options",
      [](const std::string& detector, std::size_t marker_count, const TrackerOptions& base) {
        if (marker_count == 0) throw py::value_error("marker_count must be >= 1");
        return ranked_marker_options(detector_named(detector), marker_count, base);
      },
      py::arg("detector"), py::arg("marker_count"), py::arg("base") = TrackerOptions{},
      "Tracker options for markers in decreasing flux order (tip, shaft): marker m first acquired as the m-th brightest.");

  py::class_<FrameSetTracker>(m, "FrameSetTracker",
                              "N cameras × M markers (detect_frame_set.hpp). Results: pixel (N, M, 2), found, status "
                              "(codes of detection_status_names()), covariance (N, M, 2, 2), flux_dn.")
      .def(py::init([](std::size_t camera_count, const py::object& markers, double blend_margin_px, int seen_memory_frames,
                       const py::object& frame_rate_hz) {
             std::vector<TrackerOptions> options;
             if (py::isinstance<py::int_>(markers)) {
               const int count = py::cast<int>(markers);
               if (count < 1) throw py::value_error("markers must be >= 1 or a list of TrackerOptions");
               options = ranked_marker_options(DetectorKind::kSubpixel, static_cast<std::size_t>(count));
             } else {
               options = py::cast<std::vector<TrackerOptions>>(markers);
             }
             if (camera_count == 0) throw py::value_error("camera_count must be >= 1");
             if (options.empty()) throw py::value_error("markers must not be empty");
             FrameSetOptions fo;
             if (!frame_rate_hz.is_none()) {
               const double rate = py::cast<double>(frame_rate_hz);
               if (!(rate > 0)) throw py::value_error("frame_rate_hz must be > 0");
               fo = FrameSetOptions::for_frame_rate(rate);
             } else {
               fo.seen_memory_frames = seen_memory_frames;
             }
             fo.blend_margin_px = blend_margin_px;
             fo.validate();
             return std::make_unique<FrameSetTracker>(camera_count, options, fo);
           }),
           py::arg("camera_count"), py::arg("markers") = 2, py::arg("blend_margin_px") = 3.0, py::arg("seen_memory_frames") = 3,
           py::arg("frame_rate_hz") = py::none(),
           "markers: a count (sub-pixel trackers ranked by flux) or a list of TrackerOptions (one per marker). "
           "frame_rate_hz: the cameras' rate; if given, seen_memory_frames is FrameSetOptions::for_frame_rate's "
           "(0.15 s of frames) instead.")
      .def_property_readonly("camera_count", &FrameSetTracker::camera_count)
      .def_property_readonly("marker_count", &FrameSetTracker::marker_count)
      .def(
          "start",
          [](FrameSetTracker& t, std::size_t camera, std::size_t marker, const Vec2& pixel) {
            if (camera >= t.camera_count()) throw py::value_error("camera out of range");
            if (marker >= t.marker_count()) throw py::value_error("marker out of range");
            t.start(camera, marker, pixel);
          },
          py::arg("camera"), py::arg("marker"), py::arg("pixel"))
      .def("reset", &FrameSetTracker::reset)
      .def(
          "track",
          [](FrameSetTracker& t, const py::object& images) {
            std::vector<py::array> keep;
            const std::vector<cv::Mat> views = image_views(images, "images", &keep);
            if (views.size() != t.camera_count())
              throw py::value_error("images must hold one image per camera (" + std::to_string(t.camera_count()) + ")");
            const py::ssize_t N = static_cast<py::ssize_t>(t.camera_count()), M = static_cast<py::ssize_t>(t.marker_count());
            ResultArrays out({N, M});
            {
              py::gil_scoped_release release;
              const auto& results = t.track(views);
              for (py::ssize_t c = 0; c < N; ++c)
                for (py::ssize_t k = 0; k < M; ++k) out.set(c * M + k, results[static_cast<std::size_t>(c)][static_cast<std::size_t>(k)]);
            }
            return out.dict();
          },
          py::arg("images"), "One frame set: (N, H, W) uint8 array or a list of N 2-D uint8 arrays.")
      .def(
          "track_sequence",
          [](FrameSetTracker& t, const py::array& images) {
            if (images.ndim() != 4 || !py::dtype::of<std::uint8_t>().is(images.dtype()))
              throw py::value_error("images must be a (F, N, H, W) uint8 array");
            if (static_cast<std::size_t>(images.shape(1)) != t.camera_count())
              throw py::value_error("images must hold one image per camera on axis 1 (" + std::to_string(t.camera_count()) + ")");
            const py::array c = py::array::ensure(images, py::array::c_style);
            const py::ssize_t F = c.shape(0), N = c.shape(1), H = c.shape(2), W = c.shape(3), M = static_cast<py::ssize_t>(t.marker_count());
            ResultArrays out({F, N, M});
            {
              py::gil_scoped_release release;
              std::vector<cv::Mat> views(static_cast<std::size_t>(N));
              const std::uint8_t* base = static_cast<const std::uint8_t*>(c.data());
              for (py::ssize_t f = 0; f < F; ++f) {
                for (py::ssize_t k = 0; k < N; ++k)
                  views[static_cast<std::size_t>(k)] = cv::Mat(static_cast<int>(H), static_cast<int>(W), CV_8UC1,
                                                               const_cast<std::uint8_t*>(base + (f * N + k) * H * W));
                const auto& results = t.track(views);
                for (py::ssize_t k = 0; k < N; ++k)
                  for (py::ssize_t j = 0; j < M; ++j) out.set((f * N + k) * M + j, results[static_cast<std::size_t>(k)][static_cast<std::size_t>(j)]);
              }
            }
            return out.dict();
          },
          py::arg("images"), "Frame sets in order: results over (F, N, M).");
}
