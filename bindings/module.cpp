// tiptrack._core: the pybind11 module. One file per core module, each defining bind_<module>().
#include <pybind11/pybind11.h>

namespace py = pybind11;

void bind_imu(py::module_& m);
void bind_sim(py::module_& m);
void bind_nav(py::module_& m);
void bind_vision(py::module_& m);
void bind_calibration(py::module_& m);
void bind_render_detect(py::module_& m);
void bind_fusion_eskf(py::module_& m);
void bind_fusion_thesis(py::module_& m);
void bind_fusion_trial(py::module_& m);
void bind_devices_cameras(py::module_& m);

PYBIND11_MODULE(_core, m) {
  m.doc() = "TipTrack C++ core: IMU model, trajectories and synthesis, strapdown navigation, vision, fusion";
  bind_imu(m);
  bind_sim(m);
  bind_nav(m);
  bind_vision(m);
  bind_calibration(m);
  bind_render_detect(m);
  bind_fusion_eskf(m);
  bind_fusion_thesis(m);
  bind_fusion_trial(m);
  bind_devices_cameras(m);
}
