#pragma once

namespace tiptrack {

/// The library version, as set in the top-level CMakeLists.txt.
const char* version();

}  // namespace tiptrack
