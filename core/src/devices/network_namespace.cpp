#include "tiptrack/devices/network_namespace.hpp"

#include "tiptrack/devices/camera_error.hpp"

#include <fcntl.h>
#include <sched.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <exception>
#include <thread>

namespace tiptrack::devices {

void run_in_network_namespace(const std::string& netns_path, const std::function<void()>& work) {
  if (netns_path.empty()) {
    work();
    return;
  }
  std::exception_ptr failure;
  std::thread helper([&] {
    try {
      const int fd = ::open(netns_path.c_str(), O_RDONLY | O_CLOEXEC);
      if (fd < 0)
        throw CameraError(CameraErrorKind::kNotFound, netns_path, std::string("cannot open network namespace: ") + std::strerror(errno), errno);
      const int joined = ::setns(fd, CLONE_NEWNET);
      const int saved = errno;
      ::close(fd);
      if (joined != 0)
        throw CameraError(CameraErrorKind::kNotFound, netns_path, std::string("cannot join network namespace: ") + std::strerror(saved), saved);
      work();
    } catch (...) {
      failure = std::current_exception();
    }
  });
  helper.join();
  if (failure) std::rethrow_exception(failure);
}

}  // namespace tiptrack::devices
