// Python bindings of core/fusion (eskf filters). Filled in with the filters.
#include <pybind11/pybind11.h>

namespace py = pybind11;

void bind_fusion_eskf(py::module_& /*m*/) {}
