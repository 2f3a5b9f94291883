// tiptrack._core calibration API: chessboard detection, single/stereo calibration, joint bundle adjustment.
// Poses cross the boundary as 4×4 homogeneous numpy arrays (metres); image points as N×2 arrays (px).
#include "tiptrack/vision/calib_bundle.hpp"
#include "tiptrack/vision/calib_detect.hpp"
#include "tiptrack/vision/calib_stereo.hpp"

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

namespace py = pybind11;
namespace tv = tiptrack::vision;

namespace {

using Matrix4 = Eigen::Matrix4d;

std::vector<Matrix4> to_matrices(const std::vector<Eigen::Isometry3d>& poses) {
  std::vector<Matrix4> out;
  for (const auto& pose : poses) out.push_back(pose.matrix());
  return out;
}

}  // namespace

void bind_calibration(py::module_& m) {

  py::class_<tv::ChessboardSpec>(m, "ChessboardSpec", "Chessboard target: inner corners and square size (m).")
      .def(py::init([](int cols, int rows, double square_m) {
             tv::ChessboardSpec spec{cols, rows, square_m};
             spec.validate();
             return spec;
           }),
           py::arg("inner_cols"), py::arg("inner_rows"), py::arg("square_m"))
      .def_readonly("inner_cols", &tv::ChessboardSpec::inner_cols)
      .def_readonly("inner_rows", &tv::ChessboardSpec::inner_rows)
      .def_readonly("square_m", &tv::ChessboardSpec::square_m)
      .def_property_readonly("corner_count", &tv::ChessboardSpec::corner_count)
      .def("object_points", &tv::ChessboardSpec::object_points, "N×3 corner coordinates in the board frame, m");

  py::class_<tv::CornerDetection>(m, "CornerDetection")
      .def_readonly("found", &tv::CornerDetection::found)
      .def_readonly("corners", &tv::CornerDetection::corners)
      .def_readonly("reason", &tv::CornerDetection::reason)
      .def_readonly("width", &tv::CornerDetection::width)
      .def_readonly("height", &tv::CornerDetection::height)
      .def_property_readonly("method",
                             [](const tv::CornerDetection& d) {
                               switch (d.method) {
                                 case tv::CornerDetection::Method::kClassic: return "classic";
                                 case tv::CornerDetection::Method::kSectorBased: return "sector-based";
                                 default: return "none";
                               }
                             },
                             "which detector found the grid: classic, sector-based or none")
      .def_readonly("reordered", &tv::CornerDetection::reordered, "grid unmirrored or turned by the order rules")
      .def_readonly("grid_irregularity", &tv::CornerDetection::grid_irregularity,
                    "largest second difference of the grid / corner spacing");
  m.def("detect_chessboard_file", &tv::detect_chessboard_file, py::arg("path"), py::arg("board"),
        py::call_guard<py::gil_scoped_release>(),
        "Read an image and detect the chessboard (calib_detect.hpp: findChessboardCorners, sector-based second "
        "pass, cornerSubPix, order rules, grid check).");
  m.def(
      "detect_chessboard",
      [](py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast> image, const tv::ChessboardSpec& board) {
        if (image.ndim() != 2)
          throw std::invalid_argument("detect_chessboard: image must be a 2-D uint8 array (gray), got " +
                                      std::to_string(image.ndim()) + " dimensions");
        // A view of the numpy buffer (no copy); the array outlives the call.
        const cv::Mat view(static_cast<int>(image.shape(0)), static_cast<int>(image.shape(1)), CV_8UC1,
                           const_cast<std::uint8_t*>(image.data()), static_cast<std::size_t>(image.strides(0)));
        py::gil_scoped_release release;
        return tv::detect_chessboard(view, board);
      },
      py::arg("image"), py::arg("board"), "Detect the chessboard in an 8-bit gray image (H×W uint8 array).");

  py::class_<tv::SingleCalibration>(m, "SingleCalibration")
      .def_readonly("K", &tv::SingleCalibration::K)
      .def_readonly("D", &tv::SingleCalibration::D)
      .def_readonly("sigma", &tv::SingleCalibration::sigma)
      .def_readonly("width", &tv::SingleCalibration::width)
      .def_readonly("height", &tv::SingleCalibration::height)
      .def_readonly("rms_px", &tv::SingleCalibration::rms_px)
      .def_readonly("view_rms_px", &tv::SingleCalibration::view_rms_px)
      .def_property_readonly("T_cam_board", [](const tv::SingleCalibration& s) { return to_matrices(s.T_cam_board); });
  m.def(
      "calibrate_single_camera",
      [](const std::vector<tv::ImagePoints>& views, const tv::ChessboardSpec& board, int width, int height,
         bool fix_k3) {
        tv::SingleCalibrationOptions options;
        options.fix_k3 = fix_k3;
        return tv::calibrate_single_camera(views, board, width, height, options);
      },
      py::arg("views"), py::arg("board"), py::arg("width"), py::arg("height"), py::arg("fix_k3") = false,
      py::call_guard<py::gil_scoped_release>());

  py::class_<tv::StereoCalibration>(m, "StereoCalibration")
      .def_property_readonly("T_right_left", [](const tv::StereoCalibration& s) { return Matrix4(s.T_right_left.matrix()); })
      .def_property_readonly("T_left_right", [](const tv::StereoCalibration& s) { return Matrix4(s.T_left_right().matrix()); })
      .def_readonly("rms_px", &tv::StereoCalibration::rms_px)
      .def_readonly("view_count", &tv::StereoCalibration::view_count)
      .def_property_readonly("baseline_m", &tv::StereoCalibration::baseline_m)
      .def_property_readonly("rotation_deg", &tv::StereoCalibration::rotation_deg);
  m.def("calibrate_stereo_pair", &tv::calibrate_stereo_pair, py::arg("left_views"), py::arg("right_views"),
        py::arg("board"), py::arg("left"), py::arg("right"), py::call_guard<py::gil_scoped_release>());

  py::class_<tv::BoardObservation>(m, "BoardObservation")
      .def(py::init([](int camera, int view, tv::ImagePoints corners) { return tv::BoardObservation{camera, view, std::move(corners)}; }),
           py::arg("camera"), py::arg("view"), py::arg("corners"))
      .def_readonly("camera", &tv::BoardObservation::camera)
      .def_readonly("view", &tv::BoardObservation::view)
      .def_readonly("corners", &tv::BoardObservation::corners);

  py::class_<tv::RigCameraEstimate>(m, "RigCameraEstimate")
      .def_readonly("K", &tv::RigCameraEstimate::K)
      .def_readonly("D", &tv::RigCameraEstimate::D)
      .def_readonly("width", &tv::RigCameraEstimate::width)
      .def_readonly("height", &tv::RigCameraEstimate::height)
      .def_property_readonly("T_world_cam", [](const tv::RigCameraEstimate& c) { return Matrix4(c.T_world_cam.matrix()); });

  py::class_<tv::RigInitialGuess>(m, "RigInitialGuess")
      .def_readonly("cameras", &tv::RigInitialGuess::cameras)
      .def_property_readonly("T_world_board", [](const tv::RigInitialGuess& g) { return to_matrices(g.T_world_board); });

  py::class_<tv::ViewResidual>(m, "ViewResidual")
      .def_readonly("camera", &tv::ViewResidual::camera)
      .def_readonly("view", &tv::ViewResidual::view)
      .def_readonly("rms_px", &tv::ViewResidual::rms_px)
      .def_readonly("max_px", &tv::ViewResidual::max_px);

  py::class_<tv::BundleOptions>(m, "BundleOptions")
      .def(py::init([](double huber_px, bool fix_k3, bool compute_covariance, int max_iterations) {
             return tv::BundleOptions{huber_px, fix_k3, compute_covariance, max_iterations};
           }),
           py::arg("huber_px") = 0.0, py::arg("fix_k3") = false, py::arg("compute_covariance") = true,
           py::arg("max_iterations") = 200)
      .def_readwrite("huber_px", &tv::BundleOptions::huber_px)
      .def_readwrite("fix_k3", &tv::BundleOptions::fix_k3)
      .def_readwrite("compute_covariance", &tv::BundleOptions::compute_covariance)
      .def_readwrite("max_iterations", &tv::BundleOptions::max_iterations);

  py::class_<tv::BundleResult>(m, "BundleResult")
      .def_readonly("cameras", &tv::BundleResult::cameras)
      .def_readonly("intrinsic_sigma", &tv::BundleResult::intrinsic_sigma, "per camera σ of fx fy cx cy k1 k2 p1 p2 k3")
      .def_readonly("pose_sigma", &tv::BundleResult::pose_sigma, "per camera σ of T_world_cam: rotvec (rad), centre (m)")
      .def_property_readonly("T_world_board", [](const tv::BundleResult& r) { return to_matrices(r.T_world_board); })
      .def_readonly("camera_rms_px", &tv::BundleResult::camera_rms_px)
      .def_readonly("view_residuals", &tv::BundleResult::view_residuals)
      .def_readonly("reference_view", &tv::BundleResult::reference_view)
      .def_readonly("rms_px", &tv::BundleResult::rms_px)
      .def_readonly("variance_factor", &tv::BundleResult::variance_factor)
      .def_readonly("covariance_ok", &tv::BundleResult::covariance_ok)
      .def_readonly("converged", &tv::BundleResult::converged)
      .def_readonly("iterations", &tv::BundleResult::iterations)
      .def_readonly("report", &tv::BundleResult::report);

  m.def("choose_reference_view", &tv::choose_reference_view, py::arg("singles"), py::arg("view_of"),
        py::arg("view_count"));
  m.def("initial_rig_from_single", &tv::initial_rig_from_single, py::arg("singles"), py::arg("view_of"),
        py::arg("reference_view"), py::arg("view_count"));
  m.def("bundle_adjust_rig", &tv::bundle_adjust_rig, py::arg("board"), py::arg("initial"), py::arg("observations"),
        py::arg("reference_view"), py::arg("options") = tv::BundleOptions{}, py::call_guard<py::gil_scoped_release>());
}
