#pragma once
// The acquisition layer's exception: a kind the Python drivers map onto rig/tiptrack/devices/errors.py, and the
// device's message (Aravis' GError text, errno for V4L2).
#include <stdexcept>
#include <string>

namespace tiptrack::devices {

enum class CameraErrorKind {
  kNotFound,      ///< no such camera (address, id or device node)      -> DeviceDisconnected
  kTimeout,       ///< no complete answer within the deadline           -> DeviceTimeout
  kProtocol,      ///< malformed or incomplete data (lost packets)      -> DeviceProtocolError
  kRejected,      ///< the camera refused a setting or command          -> DeviceRejected
  kDisconnected,  ///< control lost, device gone                        -> DeviceDisconnected
};

const char* to_string(CameraErrorKind kind);

class CameraError : public std::runtime_error {
 public:
  CameraError(CameraErrorKind kind, const std::string& device, const std::string& message, int code = 0);
  CameraErrorKind kind() const { return kind_; }
  const std::string& device() const { return device_; }
  int code() const { return code_; }  ///< the device's own code (GError code, errno); 0 if none

 private:
  CameraErrorKind kind_;
  std::string device_;
  int code_;
};

}  // namespace tiptrack::devices
