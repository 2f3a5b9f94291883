// Python bindings of core/fusion (thesis filters). Filled in with the filters.
#include <pybind11/pybind11.h>

namespace py = pybind11;

void bind_fusion_thesis(py::module_& /*m*/) {}
