#pragma once
// An emulated GigE Vision camera: Aravis' ArvGvFakeCamera serving one EmulatedCameraFeed on one IPv4 address
// (GVCP on UDP 3956 of that address, discovery on the broadcast addresses), optionally inside a network
// namespace. Several cameras need several addresses, since each binds port 3956: on loopback inside a private
// namespace, 127.0.0.1, 127.0.0.2, … added to `lo` (Aravis' discovery then lists them all; docs/cameras.md).
//
// Frames come from the fake camera's fill-pattern callback, which runs on the fake camera's own thread each time
// its stream loop comes round: it takes the feed's oldest frame (waiting at most the fill wait, below), stamps
// the buffer with the frame's simulated time (the GVSP leader carries it to the host) and sets the fake camera's
// "gvsp-lost-ratio" for that frame's packets from the feed's faults (1.0 for a dropped frame). The fake camera
// has no packet-resend support, so a lost packet stays lost, as on a congested link. A slot with no new frame
// (the world is behind) sends nothing, and the frame id is not advanced for it: the host counts only frames
// that were really lost (faults) as dropped.
//
// Pacing (docs/cameras.md, "Pacing"). The fake camera's stream loop sleeps until the next multiple, in µs of
// g_get_real_time, of its frame-period register (Aravis' ARV_FAKE_CAMERA_REGISTER_ACQUISITION_FRAME_PERIOD_US),
// and only then fills a frame. The camera serves a GenICam description in which the AcquisitionFramePeriod
// feature (and so AcquisitionFrameRate, a converter over it) lives in a register of its own
// (kHostFramePeriodRegister): the host's setting stays the host's, read back by any client exactly as written,
// and the emulator alone writes the stream loop's register:
//   kWall:  the host's period: frames go out in wall time at the host's rate (a world faster than wall time
//           waits for them: EmulatedCameraSet.backlogged);
//   kWorld: kWorldPeriodUs (1 ms): the loop comes round every millisecond and the fill's wait on the feed is what
//           paces the frames, so they go out as fast as the world renders them (an unpaced world), or at the speed
//           factor of a paced one (its frames are published at that rate), in every case on GVSP.
// The world renders on the host's grid either way (frame_rate_hz()).
//
// Triggers: Aravis' fake camera emits in free run and on the software trigger (TriggerSource Software: its loop
// acknowledges its trigger register, polled every 1 ms here, with a fill); it offers TriggerSource Line0 but
// sends nothing in that mode, so a hardware-triggered acquisition is configured (and read back) but not
// emulated end to end. A software trigger is the world's to expose: the served description moves TriggerSoftware
// to a register of its own too (kHostTriggerRegister), which the fake camera does not watch. The world takes
// the host's trigger from there (take_software_trigger), at its first step after the host's write, so at the
// world time of the trigger; it renders and publishes that camera's frame stamped with that time, then sets the
// fake camera's own trigger (send_triggered_frame), and the loop's fill sends the frame. Nothing is published on
// the free-run grid meanwhile.
//
// A new acquisition (the host creates a stream for each, writing its port to the stream-channel register before
// AcquisitionStart) discards the frames the feed still holds from the one before: they were exposed before it.
//
// The in-process fallback (no namespaces, no sockets): register_in_process_feed(serial, feed); a host that
// opens "fake:<serial>" (AravisCamera) gets an ArvFakeDevice whose frames come from that feed. There are no
// packets, so lose_packets has no effect there; a dropped frame is skipped and the frame counter advanced, and
// an empty slot is delivered with frame id 0 (never a GVSP id), which AravisCamera skips. Aravis creates that
// fake camera with its stock description, so it keeps wall pacing at the host's rate, and the world takes a
// software trigger from the fake camera's own register (Aravis' in-process stream fills on every round whatever
// the trigger, so the frame published for it goes out on the next).
#include "tiptrack/devices/emulated_camera_feed.hpp"

#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>

typedef struct _ArvGvFakeCamera ArvGvFakeCamera;
typedef struct _ArvFakeCamera ArvFakeCamera;

namespace tiptrack::devices {

/// How the fake camera's stream loop is paced (above).
enum class CameraPacing { kWall, kWorld };

/// The trigger the host has configured: free run, the software trigger, or another source (a hardware line,
/// which the fake camera never fires).
enum class CameraTrigger { kFreeRun, kSoftware, kOther };

/// What the world reads of a camera every step.
struct HostCameraSetting {
  double frame_rate_hz = 0.0;  ///< the host's AcquisitionFrameRate; 0 if its period reads 0
  bool acquiring = false;      ///< AcquisitionStart, until AcquisitionStop
  CameraTrigger trigger = CameraTrigger::kFreeRun;
};

class EmulatedGigeCamera {
 public:
  /// Where the served description keeps AcquisitionFramePeriod: the register after the stream loop's own 0x138,
  /// which neither Aravis' fake camera nor the GigE Vision bootstrap map uses.
  static constexpr std::uint32_t kHostFramePeriodRegister = 0x13c;
  /// Where it keeps TriggerSoftware: the register after the fake camera's own 0x30c, unused likewise.
  static constexpr std::uint32_t kHostTriggerRegister = 0x310;
  /// The stream loop's period under kWorld: AcquisitionFramePeriod's own minimum in the description (1000 µs).
  static constexpr std::uint32_t kWorldPeriodUs = 1000;
  /// The longest a fill waits for a frame under kWorld (the stall wait applies under kWall). The loop serves the
  /// camera's GVCP only between fills, so this bounds how long a command (AcquisitionStop, a heartbeat) waits
  /// while the world stands still; an empty fill costs nothing but a wake-up, the loop is back within 1 ms.
  static constexpr std::chrono::milliseconds kWorldFillWait{20};

  /// Starts serving. `address`: an IPv4 address (or interface name) present in the namespace; `netns_path`:
  /// empty for the process' own namespace. Throws CameraError (kNotFound) if the camera cannot bind.
  EmulatedGigeCamera(const std::string& address, const std::string& serial_number, std::shared_ptr<EmulatedCameraFeed> feed,
                     const std::string& netns_path = "", std::chrono::nanoseconds stall_wait = std::chrono::milliseconds(150),
                     CameraPacing pacing = CameraPacing::kWorld);
  ~EmulatedGigeCamera();
  EmulatedGigeCamera(const EmulatedGigeCamera&) = delete;
  EmulatedGigeCamera& operator=(const EmulatedGigeCamera&) = delete;

  const std::string& address() const { return address_; }
  const std::string& serial_number() const { return serial_; }
  EmulatedCameraFeed& feed() { return *feed_; }

  CameraPacing pacing() const;
  /// Takes effect on the stream loop's next round.
  void set_pacing(CameraPacing pacing);

  /// The frame rate the host has configured (AcquisitionFrameRate over the AcquisitionFramePeriod register, µs),
  /// so that the world renders this camera's frames at the instants the host asked for. 0 if the period reads 0.
  double frame_rate_hz() const;

  /// Whether the host has started the acquisition (AcquisitionStart, until AcquisitionStop): a real camera sends
  /// nothing it exposed before, so the world publishes only while this holds.
  bool acquiring() const;

  CameraTrigger trigger() const;

  /// The stream loop's frame-period register (µs): what paces the fake camera in wall time (see Pacing).
  std::uint32_t stream_period_us() const;

  /// The world's read at every step: notices a new acquisition (the feed's leftovers are discarded before the
  /// world publishes anything for it), keeps the stream loop's period in step with the host's under kWall, and
  /// returns the host's setting.
  HostCameraSetting sync();

  /// True once for each software trigger the host has sent (TriggerSoftware) and the world has not yet taken:
  /// the world renders and publishes this camera's frame now, then calls send_triggered_frame(). A host trigger
  /// written again before the world took the last one is one trigger (a camera still exposing ignores it).
  bool take_software_trigger();
  /// Has the fake camera send the frame the world has just published for a software trigger.
  void send_triggered_frame();

  /// The fill-pattern callback's work (public for the C callback).
  void fill(void* buffer);

 private:
  /// Writes the stream loop's period for the pacing (mutex_ held).
  void apply_pacing_locked();
  /// Discards the feed's frames once the host has created a new stream (mutex_ held).
  void check_new_acquisition_locked();

  std::string address_, serial_;
  std::shared_ptr<EmulatedCameraFeed> feed_;
  std::chrono::nanoseconds stall_wait_;
  ArvGvFakeCamera* gv_camera_ = nullptr;
  ArvFakeCamera* fake_ = nullptr;  ///< gv_camera_'s
  // the fake camera's thread only:
  double current_loss_ = 0.0;
  std::int64_t frame_id_offset_ = 0;  ///< − empty slots so far (see fill)
  // shared by the world's thread and the fake camera's:
  mutable std::mutex mutex_;
  CameraPacing pacing_;
  std::uint32_t stream_port_ = 0;  ///< the host's stream channel port when last seen
};

/// The in-process fallback's registry (process-wide; thread-safe).
void register_in_process_feed(const std::string& serial_number, std::shared_ptr<EmulatedCameraFeed> feed);
void unregister_in_process_feed(const std::string& serial_number);
/// The frame rate a host has configured on the in-process fake camera fed by this serial's feed; 0 while no host
/// has attached (or no feed is registered).
double in_process_frame_rate_hz(const std::string& serial_number);
/// Whether a host acquires from the in-process fake camera of this serial's feed.
bool in_process_acquiring(const std::string& serial_number);
/// The trigger the host has configured on that in-process fake camera (free run while none is attached).
CameraTrigger in_process_trigger(const std::string& serial_number);
/// True once for each TriggerSoftware the host has written to that in-process fake camera (its stream thread never
/// acknowledges one: this clears the register).
bool in_process_take_software_trigger(const std::string& serial_number);
/// Installs the registered feed's fill pattern on an in-process fake camera. Returns a handle that keeps the
/// callback's data alive (hold it as long as the fake camera lives); null if no feed is registered.
std::shared_ptr<void> attach_in_process_feed(ArvFakeCamera* camera, const std::string& serial_number);

}  // namespace tiptrack::devices
