#include "tiptrack/devices/camera_error.hpp"

namespace tiptrack::devices {

const char* to_string(CameraErrorKind kind) {
  switch (kind) {
    case CameraErrorKind::kNotFound: return "not_found";
    case CameraErrorKind::kTimeout: return "timeout";
    case CameraErrorKind::kProtocol: return "protocol";
    case CameraErrorKind::kRejected: return "rejected";
    case CameraErrorKind::kDisconnected: return "disconnected";
  }
  return "unknown";
}

CameraError::CameraError(CameraErrorKind kind, const std::string& device, const std::string& message, int code)
    : std::runtime_error(device + ": " + message), kind_(kind), device_(device), code_(code) {}

}  // namespace tiptrack::devices
