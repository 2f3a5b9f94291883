#pragma once
// One camera's frame and a frame set of N cameras, as the acquisition layer hands them out.
//
// Timestamps are the device's (GigE Vision: the GVSP leader's timestamp; V4L2: the driver's buffer timestamp),
// in ns. The emulated cameras stamp their frames with simulated time, so that a frame set's timestamps are the
// simulation instants its images were rendered at.
#include <cstdint>
#include <string>
#include <vector>

namespace tiptrack::devices {

/// A complete Mono8 image, row-major, width·height bytes.
struct CameraFrame {
  int camera = 0;                 ///< index in the camera set
  std::int64_t t_ns = 0;          ///< device timestamp
  std::uint64_t frame_id = 0;     ///< the device's frame counter (GVSP block id, V4L2 sequence)
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> pixels;
};

/// One frame per camera, in camera order, whose timestamps lie within the set's skew bound.
struct FrameSet {
  std::vector<CameraFrame> frames;
  std::int64_t skew_ns = 0;       ///< max t_ns − min t_ns over the set
};

/// What one camera's reader has seen.
struct CameraCounters {
  std::uint64_t frames = 0;       ///< complete frames delivered
  std::uint64_t dropped = 0;      ///< frames that never arrived (gaps in the frame counter)
  std::uint64_t incomplete = 0;   ///< buffers that arrived incomplete (lost packets, timeouts, size mismatch)
  std::uint64_t underruns = 0;    ///< frames the device had but no free buffer to receive (stream underruns)
};

/// Identity of one opened camera, for the station's self-check.
struct CameraIdentity {
  std::string id;                 ///< what it was opened by (address, device id, /dev/videoN)
  std::string protocol;           ///< "GigEVision", "USB3Vision", "Fake", "V4L2"
  std::string vendor;
  std::string model;
  std::string serial_number;
  std::string firmware;
  int width = 0;
  int height = 0;
};

}  // namespace tiptrack::devices
