#include "tiptrack/devices/emulated_gige_camera.hpp"

#include "tiptrack/devices/camera_error.hpp"
#include "tiptrack/devices/network_namespace.hpp"

#include <arv.h>
#include <glib/gstdio.h>

#include <algorithm>
#include <cstdio>
#include <map>
#include <mutex>
#include <stdexcept>

namespace tiptrack::devices {

namespace {

/// GigE Vision bootstrap register SCP0 (stream channel 0 port; the port in its low 16 bits): the host writes it
/// when it creates a stream, i.e. before every acquisition here (AravisCamera::prepare creates one each time).
constexpr guint32 kStreamChannel0PortRegister = 0x0d00;
/// How often the fake camera's loop polls for a software trigger (Hz, wall time): the trigger's latency.
constexpr double kTriggerPollHz = 1000.0;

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

double frame_rate_from_period(ArvFakeCamera* camera, guint32 period_register) {
  const std::uint32_t period_us = read_register(camera, period_register);
  return period_us == 0 ? 0.0 : 1e6 / static_cast<double>(period_us);
}

CameraTrigger trigger_of(ArvFakeCamera* camera) {
  if (read_register(camera, ARV_FAKE_CAMERA_REGISTER_TRIGGER_MODE) == 0) return CameraTrigger::kFreeRun;
  return arv_fake_camera_is_in_software_trigger_mode(camera) ? CameraTrigger::kSoftware : CameraTrigger::kOther;
}

/// Moves the <Address> of the IntReg named `node` in a GenICam description from `from` to `to`; false if that
/// node does not have that address (another Aravis' description).
bool move_register(std::string* xml, const std::string& node, std::uint32_t from, std::uint32_t to) {
  char address[40];
  std::snprintf(address, sizeof address, "<Address>0x%x</Address>", from);
  const std::string stock = address;
  const std::size_t begin = xml->find("<IntReg Name=\"" + node + "\"");
  const std::size_t end = begin == std::string::npos ? begin : xml->find("</IntReg>", begin);
  const std::size_t at = begin == std::string::npos ? begin : xml->find(stock, begin);
  if (end == std::string::npos || at == std::string::npos || at > end) return false;
  std::snprintf(address, sizeof address, "<Address>0x%x</Address>", to);
  xml->replace(at, stock.size(), address);
  return true;
}

/// Aravis' fake-camera description with two features' registers moved out of the fake camera's own (see the
/// header): AcquisitionFramePeriod (so AcquisitionFrameRate) from the stream loop's period register to
/// kHostFramePeriodRegister, TriggerSoftware from the register the loop acknowledges to kHostTriggerRegister.
/// Nothing else changes. The stock text comes from a throw-away fake camera (arv_fake_camera_get_genicam_xml:
/// the description Aravis serves). Empty if either node is not where this Aravis (0.8) has it.
std::string served_description_text() {
  ArvFakeCamera* stock = arv_fake_camera_new("TIPTRACKXML");
  if (stock == nullptr) return {};
  size_t size = 0;
  const char* text = arv_fake_camera_get_genicam_xml(stock, &size);
  std::string xml = text == nullptr ? std::string() : std::string(text, size);
  g_object_unref(stock);
  const bool moved = move_register(&xml, "AcquisitionFramePeriodRegister", ARV_FAKE_CAMERA_REGISTER_ACQUISITION_FRAME_PERIOD_US,
                                   EmulatedGigeCamera::kHostFramePeriodRegister) &&
                     move_register(&xml, "TriggerSoftwareCommandRegister", ARV_FAKE_CAMERA_REGISTER_TRIGGER_SOFTWARE,
                                   EmulatedGigeCamera::kHostTriggerRegister);
  return moved ? xml : std::string();
}

/// The description above, once per process.
const std::string& served_description() {
  static const std::string xml = served_description_text();
  return xml;
}

/// The fake camera reads its description from a file (arv_gv_fake_camera_new_full): written to a temporary file
/// for the constructor's call and removed as soon as it returns (the camera keeps the text).
class DescriptionFile {
 public:
  explicit DescriptionFile(const std::string& text) {
    GError* error = nullptr;
    const gint fd = g_file_open_tmp("tiptrack-fake-camera-XXXXXX.xml", &path_, &error);
    if (fd < 0) {
      const std::string message = error != nullptr ? error->message : "unknown error";
      g_clear_error(&error);
      throw CameraError(CameraErrorKind::kRejected, "fake camera", "cannot write its GenICam description: " + message);
    }
    g_close(fd, nullptr);
    if (!g_file_set_contents(path_, text.data(), static_cast<gssize>(text.size()), &error)) {
      const std::string message = error != nullptr ? error->message : "unknown error";
      g_clear_error(&error);
      g_unlink(path_);
      g_free(path_);
      throw CameraError(CameraErrorKind::kRejected, "fake camera", "cannot write its GenICam description: " + message);
    }
  }
  ~DescriptionFile() {
    g_unlink(path_);
    g_free(path_);
  }
  DescriptionFile(const DescriptionFile&) = delete;
  DescriptionFile& operator=(const DescriptionFile&) = delete;
  const char* path() const { return path_; }

 private:
  gchar* path_ = nullptr;
};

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
  ArvFakeCamera* camera = nullptr;  ///< the attached host's, while it lives (registry mutex)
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
                                       std::chrono::nanoseconds stall_wait, CameraPacing pacing)
    : address_(address), serial_(serial_number), feed_(std::move(feed)), stall_wait_(stall_wait), pacing_(pacing) {
  if (!feed_) throw std::invalid_argument("EmulatedGigeCamera feed must not be null");
  if (serial_.empty() || serial_.size() >= 16) throw std::invalid_argument("EmulatedGigeCamera serial_number must have 1..15 characters");
  const std::string& description = served_description();
  if (description.empty())
    throw CameraError(CameraErrorKind::kRejected, address_,
                      "this Aravis' fake-camera description does not have AcquisitionFramePeriodRegister at 0x138 and "
                      "TriggerSoftwareCommandRegister at 0x30c to move");
  {
    const DescriptionFile file(description);
    run_in_network_namespace(netns_path, [&] { gv_camera_ = arv_gv_fake_camera_new_full(address_.c_str(), serial_.c_str(), file.path()); });
  }
  if (gv_camera_ == nullptr || !arv_gv_fake_camera_is_running(gv_camera_)) {
    if (gv_camera_ != nullptr) g_object_unref(gv_camera_);
    gv_camera_ = nullptr;
    throw CameraError(CameraErrorKind::kNotFound, address_, "the fake GigE camera cannot listen on this address" +
                                                                (netns_path.empty() ? std::string() : " in " + netns_path));
  }
  fake_ = arv_gv_fake_camera_get_fake_camera(gv_camera_);
  set_image_size(fake_, feed_->width(), feed_->height());
  // the host's period starts as the fake camera's own default (what AcquisitionFrameRate read before a host set it)
  arv_fake_camera_write_register(fake_, kHostFramePeriodRegister,
                                 read_register(fake_, ARV_FAKE_CAMERA_REGISTER_ACQUISITION_FRAME_PERIOD_US));
  arv_fake_camera_set_trigger_frequency(fake_, kTriggerPollHz);
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    stream_port_ = read_register(fake_, kStreamChannel0PortRegister);
    apply_pacing_locked();
  }
  arv_fake_camera_set_fill_pattern(fake_, gige_fill_pattern, this);
}

EmulatedGigeCamera::~EmulatedGigeCamera() {
  feed_->close();  // a fill waiting for a frame returns at once
  g_object_unref(gv_camera_);  // joins the fake camera's thread
}

CameraPacing EmulatedGigeCamera::pacing() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return pacing_;
}

void EmulatedGigeCamera::set_pacing(CameraPacing pacing) {
  const std::lock_guard<std::mutex> lock(mutex_);
  pacing_ = pacing;
  apply_pacing_locked();
}

double EmulatedGigeCamera::frame_rate_hz() const { return frame_rate_from_period(fake_, kHostFramePeriodRegister); }

bool EmulatedGigeCamera::acquiring() const { return arv_fake_camera_get_acquisition_status(fake_) != 0; }

CameraTrigger EmulatedGigeCamera::trigger() const { return trigger_of(fake_); }

std::uint32_t EmulatedGigeCamera::stream_period_us() const {
  return read_register(fake_, ARV_FAKE_CAMERA_REGISTER_ACQUISITION_FRAME_PERIOD_US);
}

void EmulatedGigeCamera::apply_pacing_locked() {
  // Only this camera writes the stream loop's register (no feature maps it any more); the loop reads it at the
  // top of each round. A host period of 0 (a raw register write; the feature's minimum is 1000 µs) is not applied.
  const std::uint32_t want = pacing_ == CameraPacing::kWorld ? kWorldPeriodUs : read_register(fake_, kHostFramePeriodRegister);
  if (want != 0 && read_register(fake_, ARV_FAKE_CAMERA_REGISTER_ACQUISITION_FRAME_PERIOD_US) != want)
    arv_fake_camera_write_register(fake_, ARV_FAKE_CAMERA_REGISTER_ACQUISITION_FRAME_PERIOD_US, want);
}

void EmulatedGigeCamera::check_new_acquisition_locked() {
  // Called by the world (sync, before it publishes anything in a step) and by every fill (before it takes a
  // frame): whichever sees the host's new stream first discards what the feed holds, and since the world checks
  // before publishing, no frame of the new acquisition is discarded.
  const std::uint32_t port = read_register(fake_, kStreamChannel0PortRegister);
  if (port == stream_port_) return;
  stream_port_ = port;
  feed_->discard_queued();
}

HostCameraSetting EmulatedGigeCamera::sync() {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    check_new_acquisition_locked();  // before the acquisition status is read: see check_new_acquisition_locked
    apply_pacing_locked();
  }
  HostCameraSetting setting;
  setting.frame_rate_hz = frame_rate_hz();
  setting.acquiring = acquiring();
  setting.trigger = trigger();
  return setting;
}

bool EmulatedGigeCamera::take_software_trigger() {
  // The host's TriggerSoftware lands in kHostTriggerRegister, which the fake camera does not watch: only the
  // world consumes it, at its first step after the host's write (the host's GVCP write is acknowledged once the
  // register holds it, and the world steps only while the host waits, after that).
  const std::lock_guard<std::mutex> lock(mutex_);
  if (read_register(fake_, kHostTriggerRegister) != 1) return false;
  arv_fake_camera_write_register(fake_, kHostTriggerRegister, 0);
  return true;
}

void EmulatedGigeCamera::send_triggered_frame() {
  // The fake camera's own trigger: its loop acknowledges it within 1 / kTriggerPollHz and fills, taking the frame
  // the world has just published.
  arv_fake_camera_write_register(fake_, ARV_FAKE_CAMERA_REGISTER_TRIGGER_SOFTWARE, 1);
}

void EmulatedGigeCamera::fill(void* raw_buffer) {
  auto* buffer = static_cast<ArvBuffer*>(raw_buffer);
  std::chrono::nanoseconds wait = stall_wait_;
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    check_new_acquisition_locked();
    apply_pacing_locked();
    if (pacing_ == CameraPacing::kWorld) wait = std::min<std::chrono::nanoseconds>(wait, kWorldFillWait);
  }
  const int width = static_cast<int>(read_register(fake_, ARV_FAKE_CAMERA_REGISTER_WIDTH));
  const int height = static_cast<int>(read_register(fake_, ARV_FAKE_CAMERA_REGISTER_HEIGHT));
  const guint64 fake_id = arv_buffer_get_frame_id(buffer);
  const Emission e = feed_->take(wait, buffer_pixels(buffer), width, height);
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
  return camera == nullptr ? 0.0 : frame_rate_from_period(camera, ARV_FAKE_CAMERA_REGISTER_ACQUISITION_FRAME_PERIOD_US);
}

bool in_process_acquiring(const std::string& serial_number) {
  std::lock_guard<std::mutex> lock(registry_mutex());
  ArvFakeCamera* camera = attached_camera(serial_number);
  return camera != nullptr && arv_fake_camera_get_acquisition_status(camera) != 0;
}

CameraTrigger in_process_trigger(const std::string& serial_number) {
  std::lock_guard<std::mutex> lock(registry_mutex());
  ArvFakeCamera* camera = attached_camera(serial_number);
  return camera == nullptr ? CameraTrigger::kFreeRun : trigger_of(camera);
}

bool in_process_take_software_trigger(const std::string& serial_number) {
  // The host's ArvFakeDevice writes the register in its own call; Aravis' in-process stream fills on every tick
  // whatever the trigger, so the world's claim is the acknowledgement.
  std::lock_guard<std::mutex> lock(registry_mutex());
  ArvFakeCamera* camera = attached_camera(serial_number);
  if (camera == nullptr || read_register(camera, ARV_FAKE_CAMERA_REGISTER_TRIGGER_SOFTWARE) != 1) return false;
  arv_fake_camera_write_register(camera, ARV_FAKE_CAMERA_REGISTER_TRIGGER_SOFTWARE, 0);
  return true;
}

namespace {
/// GObject weak-reference notify: the host's in-process fake camera is being disposed (it closed the device), so
/// the world's per-step reads (in_process_*) stop touching it. Runs before its memory goes, and waits for a read
/// in progress (the registry mutex). `data` is a reference to the entry the weak reference kept alive.
void in_process_camera_gone(gpointer data, GObject* dying) {
  const std::unique_ptr<std::shared_ptr<InProcessFeed>> entry(static_cast<std::shared_ptr<InProcessFeed>*>(data));
  std::lock_guard<std::mutex> lock(registry_mutex());
  if ((*entry)->camera == reinterpret_cast<ArvFakeCamera*>(dying)) (*entry)->camera = nullptr;
}
}  // namespace

std::shared_ptr<void> attach_in_process_feed(ArvFakeCamera* camera, const std::string& serial_number) {
  std::shared_ptr<InProcessFeed> entry;
  {
    std::lock_guard<std::mutex> lock(registry_mutex());
    auto it = registry().find(serial_number);
    if (it == registry().end()) return nullptr;
    entry = it->second;
    entry->camera = camera;
  }
  // the weak reference holds the entry (the fill's data) until the camera has gone
  g_object_weak_ref(G_OBJECT(camera), in_process_camera_gone, new std::shared_ptr<InProcessFeed>(entry));
  set_image_size(camera, entry->feed->width(), entry->feed->height());
  arv_fake_camera_set_fill_pattern(camera, in_process_fill_pattern, entry.get());
  return entry;
}

}  // namespace tiptrack::devices
