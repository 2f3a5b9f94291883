# One static library, one folder per module (imu, nav, sim, ...). Sources are globbed per module so that
# adding a file to a module needs no edit here.
set(TIPTRACK_MODULES common imu nav sim vision fusion)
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
# The shipped parameter sets (rig/data, installed with the Python package); C++ tests read them here.
target_compile_definitions(tiptrack_core PRIVATE TIPTRACK_VERSION_STRING="${PROJECT_VERSION}")
target_compile_definitions(tiptrack_core PUBLIC
  TIPTRACK_DATA_DIR="${PROJECT_SOURCE_DIR}/rig/data")

if(TIPTRACK_BUILD_TESTS)
  find_package(GTest REQUIRED)
  file(GLOB test_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/tests/*.cpp")
  add_executable(tiptrack_tests ${test_sources})
  target_link_libraries(tiptrack_tests PRIVATE tiptrack::core GTest::gtest GTest::gtest_main)
  include(GoogleTest)
  gtest_discover_tests(tiptrack_tests DISCOVERY_TIMEOUT 60)
endif()
