#pragma once
// What every binding file needs to move arrays between numpy and the core: C-contiguous double arrays,
// shape checks that name the argument, row access to N×3 data, and the translation of the core's
// std::invalid_argument (the API-edge exception) into ValueError.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "tiptrack/common/types.hpp"

#include <stdexcept>
#include <string>

namespace tiptrack::bindings {

namespace py = pybind11;

using DoubleArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

inline DoubleArray matrix(py::ssize_t rows, py::ssize_t cols) { return DoubleArray({rows, cols}); }

/// An N×cols array; a single row of `cols` values is accepted as N = 1.
inline DoubleArray rows_of(const py::handle& object, py::ssize_t cols, const char* name) {
  DoubleArray a = DoubleArray::ensure(object);
  if (!a) throw py::value_error(std::string(name) + " must be a numeric array");
  if (a.ndim() == 1 && a.shape(0) == cols) a = a.reshape({py::ssize_t(1), cols});
  if (a.ndim() != 2 || a.shape(1) != cols) {
    throw py::value_error(std::string(name) + " must have shape (N, " + std::to_string(cols) + ")");
  }
  return a;
}

/// A one-dimensional array of length n (n < 0: any length).
inline DoubleArray vector_of(const py::handle& object, py::ssize_t n, const char* name) {
  DoubleArray a = DoubleArray::ensure(object);
  if (!a || a.ndim() != 1 || (n >= 0 && a.shape(0) != n)) {
    throw py::value_error(std::string(name) + " must be a one-dimensional array" +
                          (n >= 0 ? " of length " + std::to_string(n) : std::string()));
  }
  return a;
}

inline Vec3 row3(const double* p, py::ssize_t i) { return Vec3(p[3 * i], p[3 * i + 1], p[3 * i + 2]); }

inline void put3(double* p, py::ssize_t i, const Vec3& v) {
  p[3 * i] = v.x();
  p[3 * i + 1] = v.y();
  p[3 * i + 2] = v.z();
}

/// Run f, rethrowing the core's std::invalid_argument as ValueError with the core's message.
template <class F>
auto as_value_error(F&& f) -> decltype(f()) {
  try {
    return f();
  } catch (const std::invalid_argument& error) {
    throw py::value_error(error.what());
  }
}

}  // namespace tiptrack::bindings
