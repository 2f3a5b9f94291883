#pragma once
// An emulated GigE Vision camera: Aravis' ArvGvFakeCamera serving one EmulatedCameraFeed on one IPv4 address
// (GVCP on UDP 3956 of that address, discovery on the broadcast addresses), optionally inside a network
// namespace. Several cameras need several addresses, since each binds port 3956: on loopback inside a private
// namespace, 127.0.0.1, 127.0.0.2, … added to `lo` (Aravis' discovery then lists them all; docs/cameras.md).
//
// Frames come from the fake camera's fill-pattern callback, which runs on the fake camera's own thread at the
// rate the host configured: it takes the feed's oldest frame (waiting at most `stall_wait`), stamps the buffer
// with the frame's simulated time (the GVSP leader carries it to the host) and sets the fake camera's
// "gvsp-lost-ratio" for that frame's packets from the feed's faults (1.0 for a dropped frame). The fake camera
// has no packet-resend support, so a lost packet stays lost, as on a congested link. A slot with no new frame
// (the world is behind) sends nothing, and the frame id is not advanced for it: the host counts only frames
// that were really lost (faults) as dropped.
//
// The in-process fallback (no namespaces, no sockets): register_in_process_feed(serial, feed); a host that
// opens "fake:<serial>" (AravisCamera) gets an ArvFakeDevice whose frames come from that feed. There are no
// packets, so lose_packets has no effect there; a dropped frame is skipped and the frame counter advanced, and
// an empty slot is delivered with frame id 0 (never a GVSP id), which AravisCamera skips.
// Triggers: Aravis' fake camera emits in free run and on the software trigger (TriggerSource Software); it
// offers TriggerSource Line0 but sends nothing in that mode, so a hardware-triggered acquisition is configured
// (and read back) but not emulated end to end.
#include "tiptrack/devices/emulated_camera_feed.hpp"

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>

typedef struct _ArvGvFakeCamera ArvGvFakeCamera;
typedef struct _ArvFakeCamera ArvFakeCamera;

namespace tiptrack::devices {

class EmulatedGigeCamera {
 public:
  /// Starts serving. `address`: an IPv4 address (or interface name) present in the namespace; `netns_path`:
  /// empty for the process' own namespace. Throws CameraError (kNotFound) if the camera cannot bind.
  EmulatedGigeCamera(const std::string& address, const std::string& serial_number, std::shared_ptr<EmulatedCameraFeed> feed,
                     const std::string& netns_path = "", std::chrono::nanoseconds stall_wait = std::chrono::milliseconds(150));
  ~EmulatedGigeCamera();
  EmulatedGigeCamera(const EmulatedGigeCamera&) = delete;
  EmulatedGigeCamera& operator=(const EmulatedGigeCamera&) = delete;

  const std::string& address() const { return address_; }
  const std::string& serial_number() const { return serial_; }
  EmulatedCameraFeed& feed() { return *feed_; }

  /// The frame rate the host has configured (AcquisitionFrameRate, which the fake camera keeps as its
  /// AcquisitionFramePeriod register in µs), so that the world renders this camera's frames at the instants the
  /// host asked for. 0 if the period register reads 0.
  double frame_rate_hz() const;

  /// Whether the host has started the acquisition (AcquisitionStart, until AcquisitionStop): a real camera sends
  /// nothing it exposed before, so the world publishes only while this holds.
  bool acquiring() const;

  /// The fill-pattern callback's work (public for the C callback).
  void fill(void* buffer);

 private:
  std::string address_, serial_;
  std::shared_ptr<EmulatedCameraFeed> feed_;
  std::chrono::nanoseconds stall_wait_;
  ArvGvFakeCamera* gv_camera_ = nullptr;
  double current_loss_ = 0.0;
  std::int64_t frame_id_offset_ = 0;  ///< − empty slots so far (see fill)
};

/// The in-process fallback's registry (process-wide; thread-safe).
void register_in_process_feed(const std::string& serial_number, std::shared_ptr<EmulatedCameraFeed> feed);
void unregister_in_process_feed(const std::string& serial_number);
/// The frame rate a host has configured on the in-process fake camera fed by this serial's feed; 0 while no host
/// has attached (or no feed is registered).
double in_process_frame_rate_hz(const std::string& serial_number);
/// Whether a host acquires from the in-process fake camera of this serial's feed.
bool in_process_acquiring(const std::string& serial_number);
/// Installs the registered feed's fill pattern on an in-process fake camera. Returns a handle that keeps the
/// callback's data alive (hold it as long as the fake camera lives); null if no feed is registered.
std::shared_ptr<void> attach_in_process_feed(ArvFakeCamera* camera, const std::string& serial_number);

}  // namespace tiptrack::devices
