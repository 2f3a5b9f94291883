#include "tiptrack/devices/v4l2_camera.hpp"

#include "tiptrack/devices/camera_error.hpp"

#include <fcntl.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>

namespace tiptrack::devices {

namespace {

int xioctl(int fd, unsigned long request, void* arg) {
  int r;
  do r = ::ioctl(fd, request, arg);
  while (r == -1 && errno == EINTR);
  return r;
}

}  // namespace

void V4l2Camera::fail(CameraErrorKind kind, const std::string& what, int error_number) const {
  throw CameraError(kind, path_, what + ": " + std::strerror(error_number), error_number);
}

V4l2Camera::V4l2Camera(const std::string& device_path) : path_(device_path) {
  fd_ = ::open(path_.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
  if (fd_ < 0) fail(CameraErrorKind::kNotFound, "cannot open", errno);
  v4l2_capability cap{};
  if (xioctl(fd_, VIDIOC_QUERYCAP, &cap) != 0) {
    const int e = errno;
    ::close(fd_);
    fd_ = -1;
    fail(CameraErrorKind::kNotFound, "not a V4L2 device", e);
  }
  const std::uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
  if (!(caps & V4L2_CAP_VIDEO_CAPTURE) || !(caps & V4L2_CAP_STREAMING)) {
    ::close(fd_);
    fd_ = -1;
    throw CameraError(CameraErrorKind::kNotFound, path_, "not a streaming video capture device");
  }
  identity_.id = path_;
  identity_.protocol = "V4L2";
  identity_.vendor = reinterpret_cast<const char*>(cap.driver);
  identity_.model = reinterpret_cast<const char*>(cap.card);
  identity_.serial_number = reinterpret_cast<const char*>(cap.bus_info);
  identity_.firmware = std::to_string((cap.version >> 16) & 0xff) + "." + std::to_string((cap.version >> 8) & 0xff) + "." +
                       std::to_string(cap.version & 0xff);
  v4l2_format format{};
  format.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (xioctl(fd_, VIDIOC_G_FMT, &format) == 0) {
    identity_.width = static_cast<int>(format.fmt.pix.width);
    identity_.height = static_cast<int>(format.fmt.pix.height);
  }
}

V4l2Camera::~V4l2Camera() {
  stop();
  if (fd_ >= 0) ::close(fd_);
}

void V4l2Camera::prepare(const AcquisitionSettings& settings) {
  settings.validate();
  stop();
  if (settings.trigger != TriggerMode::kFreeRun) throw CameraError(CameraErrorKind::kRejected, path_, "V4L2 has no trigger control");
  v4l2_format format{};
  format.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (xioctl(fd_, VIDIOC_G_FMT, &format) != 0) fail(CameraErrorKind::kRejected, "VIDIOC_G_FMT", errno);
  format.fmt.pix.pixelformat = V4L2_PIX_FMT_GREY;
  format.fmt.pix.field = V4L2_FIELD_NONE;
  if (xioctl(fd_, VIDIOC_S_FMT, &format) != 0 || format.fmt.pix.pixelformat != V4L2_PIX_FMT_GREY) {
    format.fmt.pix.pixelformat = V4L2_PIX_FMT_YUYV;
    if (xioctl(fd_, VIDIOC_S_FMT, &format) != 0 || format.fmt.pix.pixelformat != V4L2_PIX_FMT_YUYV)
      throw CameraError(CameraErrorKind::kRejected, path_, "neither GREY nor YUYV is offered");
  }
  yuyv_ = format.fmt.pix.pixelformat == V4L2_PIX_FMT_YUYV;
  identity_.width = static_cast<int>(format.fmt.pix.width);
  identity_.height = static_cast<int>(format.fmt.pix.height);
  bytes_per_line_ = static_cast<int>(format.fmt.pix.bytesperline);
  if (bytes_per_line_ <= 0) bytes_per_line_ = identity_.width * (yuyv_ ? 2 : 1);

  v4l2_streamparm parm{};
  parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (xioctl(fd_, VIDIOC_G_PARM, &parm) == 0 && (parm.parm.capture.capability & V4L2_CAP_TIMEPERFRAME)) {
    parm.parm.capture.timeperframe.numerator = 1000;
    parm.parm.capture.timeperframe.denominator = static_cast<std::uint32_t>(std::lround(settings.frame_rate_hz * 1000.0));
    xioctl(fd_, VIDIOC_S_PARM, &parm);  // the driver picks the nearest interval it supports
  }
  if (settings.exposure_us > 0) {
    v4l2_control manual{V4L2_CID_EXPOSURE_AUTO, V4L2_EXPOSURE_MANUAL};
    xioctl(fd_, VIDIOC_S_CTRL, &manual);  // optional controls: many drivers have neither
    v4l2_control exposure{V4L2_CID_EXPOSURE_ABSOLUTE, static_cast<std::int32_t>(std::lround(settings.exposure_us / 100.0))};
    xioctl(fd_, VIDIOC_S_CTRL, &exposure);  // unit 100 µs
  }

  v4l2_requestbuffers request{};
  request.count = static_cast<std::uint32_t>(settings.buffer_count);
  request.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  request.memory = V4L2_MEMORY_MMAP;
  if (xioctl(fd_, VIDIOC_REQBUFS, &request) != 0) fail(CameraErrorKind::kRejected, "VIDIOC_REQBUFS", errno);
  buffers_.resize(request.count);
  for (std::uint32_t i = 0; i < request.count; ++i) {
    v4l2_buffer buffer{};
    buffer.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    buffer.memory = V4L2_MEMORY_MMAP;
    buffer.index = i;
    if (xioctl(fd_, VIDIOC_QUERYBUF, &buffer) != 0) fail(CameraErrorKind::kRejected, "VIDIOC_QUERYBUF", errno);
    void* start = ::mmap(nullptr, buffer.length, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, buffer.m.offset);
    if (start == MAP_FAILED) fail(CameraErrorKind::kRejected, "mmap", errno);
    buffers_[i] = {start, buffer.length};
    if (xioctl(fd_, VIDIOC_QBUF, &buffer) != 0) fail(CameraErrorKind::kRejected, "VIDIOC_QBUF", errno);
  }
  frame_counter_.reset();
}

void V4l2Camera::begin() {
  if (buffers_.empty()) throw CameraError(CameraErrorKind::kRejected, path_, "begin before prepare");
  v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (xioctl(fd_, VIDIOC_STREAMON, &type) != 0) fail(CameraErrorKind::kRejected, "VIDIOC_STREAMON", errno);
  streaming_ = true;
}

void V4l2Camera::unmap() noexcept {
  for (const Mapping& m : buffers_) ::munmap(m.start, m.length);
  buffers_.clear();
}

void V4l2Camera::stop() noexcept {
  if (fd_ < 0) return;
  if (streaming_) {
    v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    xioctl(fd_, VIDIOC_STREAMOFF, &type);
    streaming_ = false;
  }
  if (!buffers_.empty()) {
    unmap();
    v4l2_requestbuffers release{};
    release.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    release.memory = V4L2_MEMORY_MMAP;
    xioctl(fd_, VIDIOC_REQBUFS, &release);
  }
}

void V4l2Camera::software_trigger() { throw CameraError(CameraErrorKind::kRejected, path_, "V4L2 has no software trigger"); }

bool V4l2Camera::next_frame(std::chrono::nanoseconds timeout, CameraFrame* out) {
  if (!streaming_) throw CameraError(CameraErrorKind::kRejected, path_, "next_frame before start");
  const auto end = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(end - std::chrono::steady_clock::now()).count();
    pollfd p{fd_, POLLIN, 0};
    const int ready = ::poll(&p, 1, static_cast<int>(std::max<long long>(left, 0)));
    if (ready < 0 && errno != EINTR) fail(CameraErrorKind::kDisconnected, "poll", errno);
    if (ready <= 0) {
      if (std::chrono::steady_clock::now() >= end) return false;
      continue;
    }
    if (p.revents & (POLLERR | POLLHUP)) throw CameraError(CameraErrorKind::kDisconnected, path_, "device error or unplugged");
    v4l2_buffer buffer{};
    buffer.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    buffer.memory = V4L2_MEMORY_MMAP;
    if (xioctl(fd_, VIDIOC_DQBUF, &buffer) != 0) {
      if (errno == EAGAIN) continue;
      fail(errno == ENODEV ? CameraErrorKind::kDisconnected : CameraErrorKind::kProtocol, "VIDIOC_DQBUF", errno);
    }
    counters_.dropped = frame_counter_.observe(buffer.sequence).applied_to(counters_.dropped);
    const int width = identity_.width, height = identity_.height;
    const std::size_t needed = static_cast<std::size_t>(bytes_per_line_) * static_cast<std::size_t>(height);
    const bool complete = !(buffer.flags & V4L2_BUF_FLAG_ERROR) && buffer.bytesused >= needed;
    if (complete) {
      const auto* src = static_cast<const std::uint8_t*>(buffers_[buffer.index].start);
      out->pixels.resize(static_cast<std::size_t>(width) * static_cast<std::size_t>(height));
      for (int v = 0; v < height; ++v) {
        const std::uint8_t* row = src + static_cast<std::size_t>(v) * static_cast<std::size_t>(bytes_per_line_);
        std::uint8_t* dst = out->pixels.data() + static_cast<std::size_t>(v) * static_cast<std::size_t>(width);
        if (yuyv_)
          for (int u = 0; u < width; ++u) dst[u] = row[2 * u];
        else
          std::memcpy(dst, row, static_cast<std::size_t>(width));
      }
      out->width = width;
      out->height = height;
      out->frame_id = buffer.sequence;
      out->t_ns = static_cast<std::int64_t>(buffer.timestamp.tv_sec) * 1000000000LL + static_cast<std::int64_t>(buffer.timestamp.tv_usec) * 1000LL;
      ++counters_.frames;
    } else {
      ++counters_.incomplete;
    }
    if (xioctl(fd_, VIDIOC_QBUF, &buffer) != 0) fail(CameraErrorKind::kProtocol, "VIDIOC_QBUF", errno);
    if (complete) return true;
    if (std::chrono::steady_clock::now() >= end) return false;
  }
}

}  // namespace tiptrack::devices
