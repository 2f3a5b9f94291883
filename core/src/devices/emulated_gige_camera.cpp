#include "tiptrack/devices/emulated_gige_camera.hpp"

#include "tiptrack/devices/camera_error.hpp"
#include "tiptrack/devices/network_namespace.hpp"

#include <arv.h>

#include <map>
#include <mutex>
#include <stdexcept>

namespace tiptrack::devices {

namespace {

void gige_fill_pattern(ArvBuffer* buffer, void* user_data, guint32, guint32, ArvPixelFormat) {
  static_cast<EmulatedGigeCamera*>(user_data)->fill(buffer);
}

std::uint32_t read_register(ArvFakeCamera* camera, guint32 address) {
  guint32 value = 0;
  arv_fake_camera_read_register(camera, address, &value);
  return value;
}

void set_image_size(ArvFakeCamera* camera, int width, int height) {
  arv_fake_camera_write_register(camera, ARV_FAKE_CAMERA_REGISTER_SENSOR_WIDTH, static_cast<guint32>(width));
  arv_fake_camera_write_register(camera, ARV_FAKE_CAMERA_REGISTER_SENSOR_HEIGHT, static_cast<guint32>(height));
  arv_fake_camera_write_register(camera, ARV_FAKE_CAMERA_REGISTER_WIDTH, static_cast<guint32>(width));
  arv_fake_camera_write_register(camera, ARV_FAKE_CAMERA_REGISTER_HEIGHT, static_cast<guint32>(height));
  arv_fake_camera_write_register(camera, ARV_FAKE_CAMERA_REGISTER_PIXEL_FORMAT, ARV_PIXEL_FORMAT_MONO_8);
}

double frame_rate_from_period(ArvFakeCamera* camera) {
  const std::uint32_t period_us = read_register(camera, ARV_FAKE_CAMERA_REGISTER_ACQUISITION_FRAME_PERIOD_US);
  return period_us == 0 ? 0.0 : 1e6 / static_cast<double>(period_us);
}

/// The fake camera counts every fill (GVSP ids 1..65535, no 0); a slot that sends nothing must not look like a
/// lost frame to the host, so the id sent is the fake camera's id shifted back by the empty slots so far.
guint64 shifted_frame_id(guint64 fake_id, std::int64_t offset) {
  constexpr std::int64_t kIds = 65535;
  const std::int64_t position = ((static_cast<std::int64_t>(fake_id) - 1 + offset) % kIds + kIds) % kIds;
  return static_cast<guint64>(position + 1);
}

/// Writable data of a buffer being filled (the fill-pattern contract: the callback writes the image).
std::uint8_t* buffer_pixels(ArvBuffer* buffer) {
  return static_cast<std::uint8_t*>(const_cast<void*>(arv_buffer_get_data(buffer, nullptr)));
}

// --- in-process fallback ---

struct InProcessFeed {
  std::shared_ptr<EmulatedCameraFeed> feed;
  ArvFakeCamera* camera = nullptr;
  std::int64_t frame_id_offset = 0;  ///< + frames skipped by drop faults, − empty slots
};

std::mutex& registry_mutex() {
  static std::mutex m;
  return m;
}
std::map<std::string, std::shared_ptr<InProcessFeed>>& registry() {
  static std::map<std::string, std::shared_ptr<InProcessFeed>> r;
  return r;
}

void in_process_fill_pattern(ArvBuffer* buffer, void* user_data, guint32, guint32, ArvPixelFormat) {
  // No packets here: a dropped frame is skipped (the next one is sent, the counter advanced past it); an empty
  // slot (nothing rendered in time) is marked with frame id 0, which GVSP never uses, and AravisCamera skips it.
  auto* entry = static_cast<InProcessFeed*>(user_data);
  const int width = static_cast<int>(read_register(entry->camera, ARV_FAKE_CAMERA_REGISTER_WIDTH));
  const int height = static_cast<int>(read_register(entry->camera, ARV_FAKE_CAMERA_REGISTER_HEIGHT));
  const guint64 fake_id = arv_buffer_get_frame_id(buffer);
  for (;;) {
    const Emission e = entry->feed->take(std::chrono::milliseconds(150), buffer_pixels(buffer), width, height);
    if (!e.have_frame) {
      --entry->frame_id_offset;
      arv_buffer_set_frame_id(buffer, 0);
      return;
    }
    if (e.packet_loss_ratio >= 1.0) {
      ++entry->frame_id_offset;
      continue;
    }
    arv_buffer_set_timestamp(buffer, static_cast<guint64>(e.t_ns));
    arv_buffer_set_system_timestamp(buffer, static_cast<guint64>(e.t_ns));
    arv_buffer_set_frame_id(buffer, shifted_frame_id(fake_id, entry->frame_id_offset));
    return;
  }
}

}  // namespace

EmulatedGigeCamera::EmulatedGigeCamera(const std::string& address, const std::string& serial_number,
                                       std::shared_ptr<EmulatedCameraFeed> feed, const std::string& netns_path,
                                       std::chrono::nanoseconds stall_wait)
    : address_(address), serial_(serial_number), feed_(std::move(feed)), stall_wait_(stall_wait) {
  if (!feed_) throw std::invalid_argument("EmulatedGigeCamera feed must not be null");
  if (serial_.empty() || serial_.size() >= 16) throw std::invalid_argument("EmulatedGigeCamera serial_number must have 1..15 characters");
  run_in_network_namespace(netns_path, [&] { gv_camera_ = arv_gv_fake_camera_new(address_.c_str(), serial_.c_str()); });
  if (gv_camera_ == nullptr || !arv_gv_fake_camera_is_running(gv_camera_)) {
    if (gv_camera_ != nullptr) g_object_unref(gv_camera_);
    gv_camera_ = nullptr;
    throw CameraError(CameraErrorKind::kNotFound, address_, "the fake GigE camera cannot listen on this address" +
                                                                (netns_path.empty() ? std::string() : " in " + netns_path));
  }
  ArvFakeCamera* fake = arv_gv_fake_camera_get_fake_camera(gv_camera_);
  set_image_size(fake, feed_->width(), feed_->height());
  arv_fake_camera_set_fill_pattern(fake, gige_fill_pattern, this);
}

EmulatedGigeCamera::~EmulatedGigeCamera() {
  feed_->close();  // a fill waiting for a frame returns at once
  g_object_unref(gv_camera_);  // joins the fake camera's thread
}

double EmulatedGigeCamera::frame_rate_hz() const {
  return frame_rate_from_period(arv_gv_fake_camera_get_fake_camera(gv_camera_));
}

bool EmulatedGigeCamera::acquiring() const {
  return arv_fake_camera_get_acquisition_status(arv_gv_fake_camera_get_fake_camera(gv_camera_)) != 0;
}

void EmulatedGigeCamera::fill(void* raw_buffer) {
  auto* buffer = static_cast<ArvBuffer*>(raw_buffer);
  ArvFakeCamera* fake = arv_gv_fake_camera_get_fake_camera(gv_camera_);
  const int width = static_cast<int>(read_register(fake, ARV_FAKE_CAMERA_REGISTER_WIDTH));
  const int height = static_cast<int>(read_register(fake, ARV_FAKE_CAMERA_REGISTER_HEIGHT));
  const guint64 fake_id = arv_buffer_get_frame_id(buffer);
  const Emission e = feed_->take(stall_wait_, buffer_pixels(buffer), width, height);
  // The packets of this frame are sent right after this callback returns, on this thread, with this buffer's
  // frame id and timestamp in the GVSP leader. An empty slot sends nothing and does not advance the id.
  const double loss = e.have_frame ? e.packet_loss_ratio : 1.0;
  if (loss != current_loss_) {
    g_object_set(gv_camera_, "gvsp-lost-ratio", loss, nullptr);
    current_loss_ = loss;
  }
  if (!e.have_frame) --frame_id_offset_;
  arv_buffer_set_frame_id(buffer, shifted_frame_id(fake_id, frame_id_offset_));
  if (e.have_frame) {
    arv_buffer_set_timestamp(buffer, static_cast<guint64>(e.t_ns));
    arv_buffer_set_system_timestamp(buffer, static_cast<guint64>(e.t_ns));
  }
}

void register_in_process_feed(const std::string& serial_number, std::shared_ptr<EmulatedCameraFeed> feed) {
  if (!feed) throw std::invalid_argument("register_in_process_feed feed must not be null");
  auto entry = std::make_shared<InProcessFeed>();
  entry->feed = std::move(feed);
  std::lock_guard<std::mutex> lock(registry_mutex());
  registry()[serial_number] = entry;
}

void unregister_in_process_feed(const std::string& serial_number) {
  std::shared_ptr<InProcessFeed> entry;
  {
    std::lock_guard<std::mutex> lock(registry_mutex());
    auto it = registry().find(serial_number);
    if (it == registry().end()) return;
    entry = it->second;
    registry().erase(it);
  }
  entry->feed->close();  // a host still attached holds the entry (attach's handle) and gets no more frames
}

namespace {
/// The in-process fake camera a host has attached to this serial's feed, or null (call with the registry locked).
ArvFakeCamera* attached_camera(const std::string& serial_number) {
  auto it = registry().find(serial_number);
  return it == registry().end() ? nullptr : it->second->camera;
}
}  // namespace

double in_process_frame_rate_hz(const std::string& serial_number) {
  std::lock_guard<std::mutex> lock(registry_mutex());
  ArvFakeCamera* camera = attached_camera(serial_number);
  return camera == nullptr ? 0.0 : frame_rate_from_period(camera);
}

bool in_process_acquiring(const std::string& serial_number) {
  std::lock_guard<std::mutex> lock(registry_mutex());
  ArvFakeCamera* camera = attached_camera(serial_number);
  return camera != nullptr && arv_fake_camera_get_acquisition_status(camera) != 0;
}

std::shared_ptr<void> attach_in_process_feed(ArvFakeCamera* camera, const std::string& serial_number) {
  std::shared_ptr<InProcessFeed> entry;
  {
    std::lock_guard<std::mutex> lock(registry_mutex());
    auto it = registry().find(serial_number);
    if (it == registry().end()) return nullptr;
    entry = it->second;
  }
  entry->camera = camera;
  set_image_size(camera, entry->feed->width(), entry->feed->height());
  arv_fake_camera_set_fill_pattern(camera, in_process_fill_pattern, entry.get());
  return entry;
}

}  // namespace tiptrack::devices
