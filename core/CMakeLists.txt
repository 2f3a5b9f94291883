# One static library, one folder per module (imu, nav, sim, ...). Sources are globbed per module so that
# adding a file to a module needs no edit here.
set(TIPTRACK_MODULES common imu nav sim vision fusion devices)
set(TIPTRACK_SOURCES "")
foreach(module IN LISTS TIPTRACK_MODULES)
  file(GLOB module_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/${module}/*.cpp")
  list(APPEND TIPTRACK_SOURCES ${module_sources})
endforeach()

add_library(tiptrack_core STATIC ${TIPTRACK_SOURCES})
add_library(tiptrack::core ALIAS tiptrack_core)
target_include_directories(tiptrack_core PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/include")
target_link_libraries(tiptrack_core PUBLIC Eigen3::Eigen ${OpenCV_LIBS} Ceres::ceres PRIVATE yaml-cpp)
target_include_directories(tiptrack_core SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
target_compile_options(tiptrack_core PRIVATE -Wall -Wextra -Wpedantic)
# Camera acquisition and the emulated GigE cameras (devices/): Aravis 0.8 and its GLib (tools/bootstrap installs
# libaravis-dev). The public headers forward-declare the Aravis types, so users of the core need no Aravis headers.
# Aravis is found directly rather than through aravis-0.8.pc, whose Requires.private (libusb-1.0) has no .pc on
# Debian unless libusb-1.0-0-dev is installed; only GLib comes from pkg-config.
find_package(PkgConfig REQUIRED)
pkg_check_modules(TIPTRACK_GLIB REQUIRED IMPORTED_TARGET glib-2.0 gobject-2.0 gio-2.0)
find_path(ARAVIS_INCLUDE_DIR arv.h PATH_SUFFIXES aravis-0.8 REQUIRED)
find_library(ARAVIS_LIBRARY aravis-0.8 REQUIRED)
# Only the devices sources see the Aravis and GLib headers (the other modules compile as before).
file(GLOB devices_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/devices/*.cpp")
set(aravis_compile_options "-isystem${ARAVIS_INCLUDE_DIR}")
foreach(dir IN LISTS TIPTRACK_GLIB_INCLUDE_DIRS)
  list(APPEND aravis_compile_options "-isystem${dir}")
endforeach()
set_source_files_properties(${devices_sources} PROPERTIES COMPILE_OPTIONS "${aravis_compile_options}")
target_link_libraries(tiptrack_core PRIVATE "${ARAVIS_LIBRARY}" ${TIPTRACK_GLIB_LINK_LIBRARIES})
# The shipped parameter sets (rig/tiptrack/data, installed with the Python package); C++ tests read them here.
target_compile_definitions(tiptrack_core PRIVATE TIPTRACK_VERSION_STRING="${PROJECT_VERSION}")
target_compile_definitions(tiptrack_core PUBLIC
  TIPTRACK_DATA_DIR="${PROJECT_SOURCE_DIR}/rig/tiptrack/data")

if(TIPTRACK_BUILD_TESTS)
  find_package(GTest REQUIRED)
  file(GLOB test_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/tests/*.cpp")
  add_executable(tiptrack_tests ${test_sources})
  target_link_libraries(tiptrack_tests PRIVATE tiptrack::core GTest::gtest GTest::gtest_main)
  include(GoogleTest)
  gtest_discover_tests(tiptrack_tests DISCOVERY_TIMEOUT 60)
endif()
