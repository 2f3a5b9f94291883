#include "tiptrack/common/version.hpp"

namespace tiptrack {

const char* version() { return TIPTRACK_VERSION_STRING; }

}  // namespace tiptrack
