#include "tiptrack/devices/aravis_camera.hpp"

#include "tiptrack/devices/camera_error.hpp"
#include "tiptrack/devices/emulated_gige_camera.hpp"
#include "tiptrack/devices/network_namespace.hpp"

#include <arv.h>

#include <algorithm>
#include <cstring>

namespace tiptrack::devices {

namespace {

constexpr const char* kFakePrefix = "fake:";

CameraErrorKind kind_of(const GError* error) {
  if (error->domain != ARV_DEVICE_ERROR) return CameraErrorKind::kRejected;
  switch (error->code) {
    case ARV_DEVICE_ERROR_TIMEOUT: return CameraErrorKind::kTimeout;
    case ARV_DEVICE_ERROR_NOT_FOUND:
    case ARV_DEVICE_ERROR_NOT_CONNECTED: return CameraErrorKind::kNotFound;
    case ARV_DEVICE_ERROR_PROTOCOL_ERROR:
    case ARV_DEVICE_ERROR_TRANSFER_ERROR: return CameraErrorKind::kProtocol;
    default: return CameraErrorKind::kRejected;
  }
}

/// Throws the CameraError for a set GError (and frees it).
void check(GError* error, const std::string& device, const char* what) {
  if (error == nullptr) return;
  const CameraErrorKind kind = kind_of(error);
  const std::string message = std::string(what) + ": " + error->message;
  const int code = error->code;
  g_error_free(error);
  throw CameraError(kind, device, message, code);
}

std::string text(const char* s) { return s != nullptr ? std::string(s) : std::string(); }

}  // namespace

AravisCamera::AravisCamera(const std::string& id, const std::string& netns_path) : id_(id), netns_(netns_path) {
  GError* error = nullptr;
  run_in_network_namespace(netns_, [&] {
    if (id_.rfind(kFakePrefix, 0) == 0) {
      const std::string serial = id_.substr(std::strlen(kFakePrefix));
      ArvDevice* device = arv_fake_device_new(serial.c_str(), &error);
      if (device != nullptr) {
        in_process_fake_ = true;
        in_process_feed_ = attach_in_process_feed(arv_fake_device_get_fake_camera(ARV_FAKE_DEVICE(device)), serial);
        camera_ = arv_camera_new_with_device(device, &error);  // holds its own reference
        g_object_unref(device);
      }
    } else {
      camera_ = arv_camera_new(id_.c_str(), &error);
    }
  });
  if (camera_ == nullptr) {
    if (error == nullptr) throw CameraError(CameraErrorKind::kNotFound, id_, "no such camera");
    const std::string message = std::string("cannot open: ") + error->message;
    g_error_free(error);
    throw CameraError(CameraErrorKind::kNotFound, id_, message);
  }
  check(error, id_, "open");
  identity_.id = id_;
  identity_.protocol = in_process_fake_ ? "Fake" : arv_camera_is_gv_device(camera_) ? "GigEVision" : arv_camera_is_uv_device(camera_) ? "USB3Vision" : "Aravis";
  identity_.vendor = text(arv_camera_get_vendor_name(camera_, &error));
  check(error, id_, "vendor name");
  identity_.model = text(arv_camera_get_model_name(camera_, &error));
  check(error, id_, "model name");
  identity_.serial_number = text(arv_camera_get_device_serial_number(camera_, &error));
  if (error != nullptr) {  // not every GenICam file has DeviceSerialNumber: fall back on the device id
    g_clear_error(&error);
    identity_.serial_number = text(arv_camera_get_device_id(camera_, &error));
    g_clear_error(&error);
  }
  identity_.firmware = text(arv_device_get_string_feature_value(arv_camera_get_device(camera_), "DeviceVersion", &error));
  g_clear_error(&error);
  arv_camera_get_sensor_size(camera_, &identity_.width, &identity_.height, &error);
  check(error, id_, "sensor size");
}

AravisCamera::~AravisCamera() {
  stop();
  if (camera_ != nullptr) g_object_unref(camera_);
}

bool AravisCamera::has_trigger_line(const std::string& line) const {
  GError* error = nullptr;
  const bool available = arv_camera_is_enumeration_entry_available(camera_, "TriggerSource", line.c_str(), &error);
  g_clear_error(&error);
  return available;
}

void AravisCamera::prepare(const AcquisitionSettings& settings) {
  settings.validate();
  stop();
  GError* error = nullptr;
  arv_camera_set_region(camera_, 0, 0, identity_.width, identity_.height, &error);
  check(error, id_, "region");
  arv_camera_set_pixel_format(camera_, ARV_PIXEL_FORMAT_MONO_8, &error);
  check(error, id_, "PixelFormat Mono8");
  arv_camera_set_acquisition_mode(camera_, ARV_ACQUISITION_MODE_CONTINUOUS, &error);
  check(error, id_, "AcquisitionMode");
  if (settings.exposure_us > 0) {
    arv_camera_set_exposure_time(camera_, settings.exposure_us, &error);
    check(error, id_, "exposure time");
  }
  switch (settings.trigger) {
    case TriggerMode::kFreeRun:
      arv_camera_clear_triggers(camera_, &error);
      check(error, id_, "clear triggers");
      arv_camera_set_frame_rate(camera_, settings.frame_rate_hz, &error);
      check(error, id_, "frame rate");
      break;
    case TriggerMode::kSoftware: {
      const bool supported = arv_camera_is_software_trigger_supported(camera_, &error);
      check(error, id_, "software trigger");
      if (!supported) throw CameraError(CameraErrorKind::kRejected, id_, "the camera has no software trigger");
      arv_camera_set_trigger(camera_, "Software", &error);
      check(error, id_, "trigger Software");
      break;
    }
    case TriggerMode::kHardware:
      if (!has_trigger_line(settings.trigger_line))
        throw CameraError(CameraErrorKind::kRejected, id_, "the camera has no trigger line '" + settings.trigger_line + "'");
      arv_camera_set_trigger(camera_, settings.trigger_line.c_str(), &error);
      check(error, id_, "hardware trigger");
      break;
  }
  trigger_ = settings.trigger;
  const guint payload = arv_camera_get_payload(camera_, &error);
  check(error, id_, "payload size");
  run_in_network_namespace(netns_, [&] { stream_ = arv_camera_create_stream(camera_, nullptr, nullptr, &error); });
  if (stream_ == nullptr) {
    if (error == nullptr) throw CameraError(CameraErrorKind::kRejected, id_, "cannot create a stream");
    check(error, id_, "create stream");
  }
  for (int i = 0; i < settings.buffer_count; ++i) arv_stream_push_buffer(stream_, arv_buffer_new_allocate(payload));
  frame_counter_.reset();
}

void AravisCamera::begin() {
  if (stream_ == nullptr) throw CameraError(CameraErrorKind::kRejected, id_, "begin before prepare");
  GError* error = nullptr;
  arv_camera_start_acquisition(camera_, &error);
  if (error != nullptr) {
    g_object_unref(stream_);
    stream_ = nullptr;
    check(error, id_, "AcquisitionStart");
  }
}

void AravisCamera::stop() noexcept {
  if (stream_ == nullptr) return;
  GError* error = nullptr;
  arv_camera_stop_acquisition(camera_, &error);  // best effort: the stream goes whatever the camera says
  g_clear_error(&error);
  guint64 completed = 0, failures = 0, underruns = 0;
  arv_stream_get_statistics(stream_, &completed, &failures, &underruns);
  counters_.underruns += underruns;
  g_object_unref(stream_);
  stream_ = nullptr;
}

void AravisCamera::software_trigger() {
  if (stream_ == nullptr || trigger_ != TriggerMode::kSoftware)
    throw CameraError(CameraErrorKind::kRejected, id_, "software_trigger needs acquisition started with the software trigger");
  GError* error = nullptr;
  arv_camera_software_trigger(camera_, &error);
  check(error, id_, "TriggerSoftware");
}

bool AravisCamera::next_frame(std::chrono::nanoseconds timeout, CameraFrame* out) {
  if (stream_ == nullptr) throw CameraError(CameraErrorKind::kRejected, id_, "next_frame before start");
  const auto end = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::microseconds>(end - std::chrono::steady_clock::now());
    ArvBuffer* buffer = arv_stream_timeout_pop_buffer(stream_, static_cast<guint64>(std::max<std::int64_t>(left.count(), 0)));
    if (buffer == nullptr) return false;
    const std::uint64_t frame_id = arv_buffer_get_frame_id(buffer);
    if (in_process_fake_ && frame_id == 0) {  // the in-process feed's empty slot (emulated_gige_camera.hpp)
      arv_stream_push_buffer(stream_, buffer);
      if (std::chrono::steady_clock::now() >= end) return false;
      continue;
    }
    counters_.dropped = frame_counter_.observe(frame_id).applied_to(counters_.dropped);
    bool complete = arv_buffer_get_status(buffer) == ARV_BUFFER_STATUS_SUCCESS &&
                    arv_buffer_get_payload_type(buffer) == ARV_BUFFER_PAYLOAD_TYPE_IMAGE;
    int width = 0, height = 0;
    std::size_t expected = 0;
    const void* data = nullptr;
    if (complete) {  // an incomplete buffer may have no image part to ask about
      width = arv_buffer_get_image_width(buffer);
      height = arv_buffer_get_image_height(buffer);
      expected = static_cast<std::size_t>(std::max(width, 0)) * static_cast<std::size_t>(std::max(height, 0));
      size_t size = 0;
      // The in-process fake's fill pattern writes the image without setting the received size (Aravis-private):
      // its buffers hold the full payload by construction.
      data = in_process_fake_ ? arv_buffer_get_data(buffer, nullptr) : arv_buffer_get_image_data(buffer, &size);
      if (in_process_fake_) size = expected;
      complete = data != nullptr && expected > 0 && size >= expected &&
                 arv_buffer_get_image_pixel_format(buffer) == ARV_PIXEL_FORMAT_MONO_8;
    }
    if (complete) {
      out->t_ns = static_cast<std::int64_t>(arv_buffer_get_timestamp(buffer));
      out->frame_id = frame_id;
      out->width = width;
      out->height = height;
      out->pixels.resize(expected);
      std::memcpy(out->pixels.data(), data, expected);
      ++counters_.frames;
    } else {
      ++counters_.incomplete;
    }
    arv_stream_push_buffer(stream_, buffer);
    if (complete) return true;
    if (std::chrono::steady_clock::now() >= end) return false;
  }
}

CameraCounters AravisCamera::counters() const {
  CameraCounters c = counters_;
  if (stream_ != nullptr) {
    guint64 completed = 0, failures = 0, underruns = 0;
    arv_stream_get_statistics(stream_, &completed, &failures, &underruns);
    c.underruns += underruns;
  }
  return c;
}

}  // namespace tiptrack::devices
