cmake_minimum_required(VERSION 3.20)
project(tiptrack VERSION 0.1.0 LANGUAGES CXX)

# The C++ core, its GoogleTest suite and the pybind11 module tiptrack._core.
# Built by scikit-build-core (pip install .) or directly with CMake:
#   cmake -S . -B build -G Ninja && cmake --build build && ctest --test-dir build

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(TIPTRACK_BUILD_TESTS "Build the GoogleTest suite" ON)
option(TIPTRACK_BUILD_PYTHON "Build the pybind11 module tiptrack._core" ON)
option(TIPTRACK_BUILD_BENCH "Build the C++ benchmarks" ON)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc calib3d imgcodecs)
find_package(Ceres 2 REQUIRED)

if(TIPTRACK_BUILD_TESTS)
  enable_testing()
endif()
add_subdirectory(core)
if(TIPTRACK_BUILD_PYTHON)
  # tiptrack._core; the Python harness (rig/tiptrack) is packaged by scikit-build-core (pyproject.toml)
  add_subdirectory(bindings)
endif()
if(TIPTRACK_BUILD_BENCH)
  add_subdirectory(tools/bench)
endif()
