// tiptrack._core vision bindings: camera model, rig, layouts, coverage, thesis preset, triangulation.
// numpy in/out; points are rows ((N,3) camera/world points, (N,2) pixels); poses are 4x4 homogeneous matrices.
#include "tiptrack/vision/camera_model.hpp"
#include "tiptrack/vision/camera_rig.hpp"
#include "tiptrack/vision/coverage.hpp"
#include "tiptrack/vision/rig_layout.hpp"
#include "tiptrack/vision/thesis_rig.hpp"
#include "tiptrack/vision/triangulation.hpp"

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <string>

namespace py = pybind11;
using namespace tiptrack;

namespace {

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Points3 = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
using Points2 = Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>;

Eigen::Isometry3d isometry_from(const Eigen::Matrix4d& m) {
  if (!m.row(3).isApprox(Eigen::RowVector4d(0, 0, 0, 1))) throw py::value_error("pose must be 4x4 with last row [0,0,0,1]");
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = m.topLeftCorner<3, 3>();
  t.translation() = m.topRightCorner<3, 1>();
  if (!(t.linear().transpose() * t.linear()).isIdentity(1e-9)) throw py::value_error("pose rotation is not orthonormal");
  return t;
}

Points3 as_points3(const RowMatrix& m, const char* what) {
  if (m.cols() != 3) throw py::value_error(std::string(what) + " must have shape (N, 3)");
  return m;
}
Points2 as_points2(const RowMatrix& m, const char* what) {
  if (m.cols() != 2) throw py::value_error(std::string(what) + " must have shape (N, 2)");
  return m;
}

CameraIntrinsics intrinsics_from_kwargs(double fx, double fy, double cx, double cy, double skew, double k1, double k2,
                                        double k3, double p1, double p2, int width, int height) {
  CameraIntrinsics c;
  c.fx = fx;
  c.fy = fy;
  c.cx = cx;
  c.cy = cy;
  c.skew = skew;
  c.k1 = k1;
  c.k2 = k2;
  c.k3 = k3;
  c.p1 = p1;
  c.p2 = p2;
  c.width = width;
  c.height = height;
  return c;
}

py::dict result_to_dict(const TriangulationResult& r, std::size_t cameras) {
  py::dict d;
  d["ok"] = r.ok;
  d["point"] = Vec3(r.point_world);
  d["covariance"] = Mat3(r.covariance);
  d["observed"] = r.observed;
  d["used"] = r.used;
  d["rms_reprojection_px"] = r.rms_reprojection_px;
  d["iterations"] = r.iterations;
  Eigen::VectorXd reprojection(cameras), ray_mm(cameras);
  std::vector<bool> inlier(cameras), observed(cameras);
  for (std::size_t i = 0; i < cameras; ++i) {
    reprojection[i] = r.reprojection_px[i];
    ray_mm[i] = 1e3 * r.ray_residual_m[i];  // mm at the edge
    inlier[i] = r.inlier[i];
    observed[i] = r.observed_by[i];
  }
  d["reprojection_px"] = reprojection;
  d["ray_residual_mm"] = ray_mm;
  d["inlier"] = py::array(py::cast(inlier)).attr("astype")("bool");
  d["observed_by"] = py::array(py::cast(observed)).attr("astype")("bool");
  return d;
}

using Triangulator = TriangulationResult (*)(const CameraRig&, const PixelObservation*, int, const TriangulationOptions&);

Triangulator triangulator_named(const std::string& method) {
  if (method == "robust") return &triangulate_robust;
  if (method == "nview") return &triangulate_nview;
  if (method == "thesis") return &triangulate_adjacent_pairs;
  throw py::value_error("method must be 'robust', 'nview' or 'thesis' (got '" + method + "')");
}

/// pixels (N_cameras, 2), NaN rows = not seen.
int observations_from(const CameraRig& rig, const Points2& pixels, const Eigen::VectorXd& sigma,
                      std::array<PixelObservation, kMaxTriangulationViews>* out) {
  if (static_cast<std::size_t>(pixels.rows()) != rig.size()) throw py::value_error("pixels must have one row per rig camera");
  if (rig.size() > static_cast<std::size_t>(kMaxTriangulationViews)) throw py::value_error("at most 16 cameras");
  int n = 0;
  for (Eigen::Index i = 0; i < pixels.rows(); ++i) {
    if (!pixels.row(i).allFinite()) continue;
    (*out)[n++] = PixelObservation{static_cast<int>(i), pixels.row(i).transpose(), sigma.size() == 1 ? sigma[0] : sigma[i]};
  }
  return n;
}

Eigen::VectorXd sigma_vector(const Eigen::VectorXd& sigma, std::size_t cameras) {
  if (sigma.size() != 1 && static_cast<std::size_t>(sigma.size()) != cameras) {
    throw py::value_error("sigma_px must be a scalar or one value per camera");
  }
  return sigma;
}

}  // namespace

void bind_vision(py::module_& m) {
  py::class_<CameraModel>(m, "CameraModel",
                          "Pinhole + radial (k1,k2,k3) + tangential (p1,p2) camera, OpenCV-compatible (thesis "
                          "eq. 3.2-3.5); skew is K[0,1] in pixels. Intrinsic order: fx fy skew cx cy k1 k2 k3 p1 p2.")
      .def(py::init([](double fx, double fy, double cx, double cy, double skew, double k1, double k2, double k3,
                       double p1, double p2, int width, int height) {
             return CameraModel(intrinsics_from_kwargs(fx, fy, cx, cy, skew, k1, k2, k3, p1, p2, width, height));
           }),
           py::arg("fx"), py::arg("fy"), py::arg("cx"), py::arg("cy"), py::kw_only(), py::arg("skew") = 0.0,
           py::arg("k1") = 0.0, py::arg("k2") = 0.0, py::arg("k3") = 0.0, py::arg("p1") = 0.0, py::arg("p2") = 0.0,
           py::arg("width") = 640, py::arg("height") = 480)
      .def_static(
          "from_opencv",
          [](const Mat3& K, const Eigen::VectorXd& D, int width, int height) {
            return CameraModel(CameraIntrinsics::from_opencv(K, D.data(), static_cast<int>(D.size()), width, height));
          },
          py::arg("K"), py::arg("D"), py::arg("width"), py::arg("height"),
          "From OpenCV's 3x3 K and D = [k1, k2, p1, p2(, k3(, 0, 0, 0))].")
      .def_property_readonly("K", [](const CameraModel& c) { return c.intrinsics().camera_matrix(); })
      .def_property_readonly("D", [](const CameraModel& c) { return Eigen::VectorXd(c.intrinsics().opencv_distortion()); })
      .def_property_readonly("intrinsics", [](const CameraModel& c) { return Eigen::VectorXd(c.intrinsics().as_vector()); })
      .def_property_readonly("width", [](const CameraModel& c) { return c.intrinsics().width; })
      .def_property_readonly("height", [](const CameraModel& c) { return c.intrinsics().height; })
      .def_property_readonly("monotonic_radius_sq", &CameraModel::monotonic_radius_sq)
      .def(
          "project",
          [](const CameraModel& c, const RowMatrix& points) {
            const Points3 p = as_points3(points, "points_cam");
            Points2 out(p.rows(), 2);
            for (Eigen::Index i = 0; i < p.rows(); ++i) out.row(i) = c.project(Vec3(p.row(i).transpose())).transpose();
            return out;
          },
          py::arg("points_cam"), "Pixels (N,2) of camera-frame points (N,3).")
      .def(
          "project_world",
          [](const CameraModel& c, const RowMatrix& points, const Eigen::Matrix4d& T_world_cam) {
            const Points3 p = as_points3(points, "points_world");
            const Eigen::Isometry3d t = isometry_from(T_world_cam);
            Points2 out(p.rows(), 2);
            for (Eigen::Index i = 0; i < p.rows(); ++i) out.row(i) = c.project(Vec3(p.row(i).transpose()), t).transpose();
            return out;
          },
          py::arg("points_world"), py::arg("T_world_cam"))
      .def(
          "undistort",
          [](const CameraModel& c, const RowMatrix& pixels) {
            const Points2 p = as_points2(pixels, "pixels");
            Points2 out(p.rows(), 2);
            for (Eigen::Index i = 0; i < p.rows(); ++i) out.row(i) = c.undistort(Vec2(p.row(i).transpose())).transpose();
            return out;
          },
          py::arg("pixels"), "Undistorted normalised coordinates (x', y') (N,2); NaN where not invertible.")
      .def(
          "unproject",
          [](const CameraModel& c, const RowMatrix& pixels) {
            const Points2 p = as_points2(pixels, "pixels");
            Points3 out(p.rows(), 3);
            for (Eigen::Index i = 0; i < p.rows(); ++i) out.row(i) = c.unproject(Vec2(p.row(i).transpose())).transpose();
            return out;
          },
          py::arg("pixels"), "Unit rays (N,3) in the camera frame.")
      .def(
          "jacobians",
          [](const CameraModel& c, const Vec3& point_cam) {
            Mat23 d_point;
            Mat2Intrinsics d_intrinsics;
            const Vec2 uv = c.project(point_cam, &d_point, &d_intrinsics);
            py::dict d;
            d["pixel"] = uv;
            d["point"] = Eigen::MatrixXd(d_point);
            d["intrinsics"] = Eigen::MatrixXd(d_intrinsics);
            return d;
          },
          py::arg("point_cam"))
      .def(
          "jacobians_world",
          [](const CameraModel& c, const Vec3& point_world, const Eigen::Matrix4d& T_world_cam) {
            Mat23 d_point;
            Mat26 d_pose;
            Mat2Intrinsics d_intrinsics;
            const Vec2 uv = c.project(point_world, isometry_from(T_world_cam), &d_point, &d_pose, &d_intrinsics);
            py::dict d;
            d["pixel"] = uv;
            d["point"] = Eigen::MatrixXd(d_point);
            d["pose"] = Eigen::MatrixXd(d_pose);
            d["intrinsics"] = Eigen::MatrixXd(d_intrinsics);
            return d;
          },
          py::arg("point_world"), py::arg("T_world_cam"),
          "Pose Jacobian w.r.t. [dphi, drho] of T_world_cam <- T_world_cam * Exp([dphi; drho]).");

  py::class_<CameraRig>(m, "CameraRig", "N cameras with T_world_cam (camera -> world) and T_nav_world (world -> nav).")
      .def(py::init([](const std::vector<CameraModel>& models, const std::vector<Eigen::Matrix4d>& poses,
                       const Eigen::Matrix4d& T_nav_world, std::vector<std::string> names) {
             if (models.size() != poses.size()) throw py::value_error("one T_world_cam per camera model");
             if (!names.empty() && names.size() != models.size()) throw py::value_error("one name per camera");
             std::vector<RigCamera> cameras;
             for (std::size_t i = 0; i < models.size(); ++i) {
               cameras.push_back(RigCamera{names.empty() ? "cam" + std::to_string(i + 1) : names[i], models[i],
                                           isometry_from(poses[i])});
             }
             return CameraRig(std::move(cameras), isometry_from(T_nav_world));
           }),
           py::arg("models"), py::arg("T_world_cam"), py::arg("T_nav_world") = Eigen::Matrix4d::Identity(),
           py::arg("names") = std::vector<std::string>{})
      .def("__len__", &CameraRig::size)
      .def_property_readonly("names", [](const CameraRig& r) {
        std::vector<std::string> n;
        for (const auto& c : r.cameras()) n.push_back(c.name);
        return n;
      })
      .def("model", [](const CameraRig& r, std::size_t i) { return r.camera(i).model; }, py::arg("index"))
      .def("T_world_cam", [](const CameraRig& r, std::size_t i) { return Eigen::Matrix4d(r.camera(i).T_world_cam.matrix()); },
           py::arg("index"))
      .def_property_readonly("T_nav_world", [](const CameraRig& r) { return Eigen::Matrix4d(r.T_nav_world().matrix()); })
      .def_property_readonly("centres", [](const CameraRig& r) {
        Points3 c(static_cast<Eigen::Index>(r.size()), 3);
        for (std::size_t i = 0; i < r.size(); ++i) c.row(static_cast<Eigen::Index>(i)) = r.camera(i).centre().transpose();
        return c;
      })
      .def(
          "project",
          [](const CameraRig& r, const RowMatrix& points) {
            // (N_cameras, N, 2); NaN where the camera does not see the point (VisibilityOptions defaults).
            const Points3 p = as_points3(points, "points_world");
            py::array_t<double> out({static_cast<py::ssize_t>(r.size()), static_cast<py::ssize_t>(p.rows()), py::ssize_t{2}});
            auto a = out.mutable_unchecked<3>();
            for (std::size_t c = 0; c < r.size(); ++c) {
              for (Eigen::Index i = 0; i < p.rows(); ++i) {
                Vec2 uv;
                const bool seen = r.sees(c, p.row(i).transpose(), VisibilityOptions{}, &uv);
                a(c, i, 0) = seen ? uv.x() : std::nan("");
                a(c, i, 1) = seen ? uv.y() : std::nan("");
              }
            }
            return out;
          },
          py::arg("points_world"), "Pixels (N_cameras, N, 2) of world points; NaN where not seen.");

  py::class_<ArcLayoutOptions>(m, "ArcLayoutOptions", "Arc / circle layout (thesis eq. 3.1); lengths m, angles rad.")
      .def(py::init<>())
      .def_readwrite("count", &ArcLayoutOptions::count)
      .def_readwrite("spacing", &ArcLayoutOptions::spacing)
      .def_readwrite("heading", &ArcLayoutOptions::heading)
      .def_readwrite("radius", &ArcLayoutOptions::radius)
      .def_readwrite("height", &ArcLayoutOptions::height)
      .def_readwrite("tilt", &ArcLayoutOptions::tilt)
      .def_readwrite("centre", &ArcLayoutOptions::centre)
      .def_property(
          "camera", [](const ArcLayoutOptions& o) { return CameraModel(o.intrinsics); },
          [](ArcLayoutOptions& o, const CameraModel& c) { o.intrinsics = c.intrinsics(); })
      .def_property(
          "T_nav_world", [](const ArcLayoutOptions& o) { return Eigen::Matrix4d(o.T_nav_world.matrix()); },
          [](ArcLayoutOptions& o, const Eigen::Matrix4d& t) { o.T_nav_world = isometry_from(t); });

  m.def("make_arc_rig", &make_arc_rig, py::arg("options"));
  m.def("make_line_rig", &make_line_rig, py::arg("options"), py::arg("baseline"));
  m.def("arc_baseline", &arc_baseline, py::arg("radius"), py::arg("spacing"));
  m.def(
      "camera_from_fov",
      [](double fov, int width, int height) { return CameraModel(intrinsics_from_fov(fov, width, height)); },
      py::arg("horizontal_fov"), py::arg("width"), py::arg("height"));
  m.def("radius_for_workspace", &radius_for_workspace, py::arg("workspace_width"), py::arg("horizontal_fov"),
        py::arg("height"));

  m.def("thesis_rig", &thesis_rig, "The thesis rig preset (Tables 1, 3, 4; docs/vision.md).");
  m.def("thesis_workspace_centre", &thesis_workspace_centre);
  m.def("thesis_layout_options", &thesis_layout_options);
  m.def("thesis_mean_baseline", &thesis_mean_baseline);
  m.def("closest_point_to_optical_axes", &closest_point_to_optical_axes, py::arg("rig"));
  m.def("thesis_table4", [](int i) {
    Vec3 r, t;
    thesis_table4(i, &r, &t);
    return py::make_tuple(r, t);
  }, py::arg("index"), "(rotation vector rad, translation m) of Table 4, P_c = R P_w + T.");
  m.def("thesis_table5", [] {
    py::list out;
    for (const auto& p : thesis_table5()) out.append(py::make_tuple(p.left, p.right, p.rotation_vector, p.translation));
    return out;
  }, "[(left, right, rotation vector rad, translation m)] of Table 5.");
  m.def("T_right_left", [](const CameraRig& r, std::size_t left, std::size_t right) {
    return Eigen::Matrix4d(T_right_left(r.camera(left), r.camera(right)).matrix());
  }, py::arg("rig"), py::arg("left"), py::arg("right"));

  m.def(
      "compute_coverage",
      [](const CameraRig& rig, const Vec3& minimum, const Vec3& maximum, std::array<int, 3> shape, double min_depth,
         double max_depth, double margin_px) {
        WorkspaceGrid g;
        g.minimum = minimum;
        g.maximum = maximum;
        g.nx = shape[0];
        g.ny = shape[1];
        g.nz = shape[2];
        const CoverageResult r = compute_coverage(rig, g, VisibilityOptions{min_depth, max_depth, margin_px});
        py::array_t<int> counts({shape[2], shape[1], shape[0]});
        std::copy(r.counts.begin(), r.counts.end(), counts.mutable_data());
        py::dict d;
        d["counts"] = counts;  // indexed [iz, iy, ix]
        d["fraction_at_least_2"] = r.fraction_at_least_2;
        d["fraction_at_least_3"] = r.fraction_at_least_3;
        d["mean_count"] = r.mean_count;
        return d;
      },
      py::arg("rig"), py::arg("minimum"), py::arg("maximum"), py::arg("shape") = std::array<int, 3>{21, 21, 21},
      py::arg("min_depth") = 0.05, py::arg("max_depth") = 1e9, py::arg("margin_px") = 0.0,
      "Cameras seeing each cell centre of the box; counts[iz, iy, ix].");

  m.def(
      "triangulate",
      [](const CameraRig& rig, const RowMatrix& pixels, const std::string& method, const Eigen::VectorXd& sigma_px,
         double inlier_threshold_px) {
        std::array<PixelObservation, kMaxTriangulationViews> obs;
        const int n = observations_from(rig, as_points2(pixels, "pixels"), sigma_vector(sigma_px, rig.size()), &obs);
        TriangulationOptions options;
        options.inlier_threshold_px = inlier_threshold_px;
        return result_to_dict(triangulator_named(method)(rig, obs.data(), n, options), rig.size());
      },
      py::arg("rig"), py::arg("pixels"), py::arg("method") = "robust",
      py::arg("sigma_px") = Eigen::VectorXd::Constant(1, 1.0), py::arg("inlier_threshold_px") = 3.0,
      "Triangulate one point; pixels (N_cameras, 2), NaN rows = not seen. method: robust | nview | thesis.");
  m.def(
      "triangulate_batch",
      [](const CameraRig& rig, const py::array_t<double, py::array::c_style | py::array::forcecast>& pixels,
         const std::string& method, double sigma_px, double inlier_threshold_px) {
        if (pixels.ndim() != 3 || static_cast<std::size_t>(pixels.shape(1)) != rig.size() || pixels.shape(2) != 2) {
          throw py::value_error("pixels must have shape (frames, N_cameras, 2)");
        }
        const Triangulator triangulate = triangulator_named(method);
        const auto in = pixels.unchecked<3>();
        const py::ssize_t frames = pixels.shape(0), cams = pixels.shape(1);
        py::array_t<double> points({frames, py::ssize_t{3}});
        py::array_t<bool> ok(frames), inlier({frames, cams});
        auto p = points.mutable_unchecked<2>();
        auto o = ok.mutable_unchecked<1>();
        auto l = inlier.mutable_unchecked<2>();
        TriangulationOptions options;
        options.inlier_threshold_px = inlier_threshold_px;
        {
          py::gil_scoped_release release;
          for (py::ssize_t f = 0; f < frames; ++f) {
            std::array<PixelObservation, kMaxTriangulationViews> obs;
            int n = 0;
            for (py::ssize_t c = 0; c < cams; ++c) {
              const Vec2 uv(in(f, c, 0), in(f, c, 1));
              if (uv.allFinite()) obs[n++] = PixelObservation{static_cast<int>(c), uv, sigma_px};
            }
            const TriangulationResult r = triangulate(rig, obs.data(), n, options);
            o(f) = r.ok;
            for (int k = 0; k < 3; ++k) p(f, k) = r.point_world[k];
            for (py::ssize_t c = 0; c < cams; ++c) l(f, c) = r.inlier[c];
          }
        }
        return py::make_tuple(points, ok, inlier);
      },
      py::arg("rig"), py::arg("pixels"), py::arg("method") = "robust", py::arg("sigma_px") = 1.0,
      py::arg("inlier_threshold_px") = 3.0, "Frames at once: returns (points (F,3), ok (F,), inlier (F,N)).");
}
