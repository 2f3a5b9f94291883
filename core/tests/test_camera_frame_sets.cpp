// Frame-set assembly with the skew bound, frame-counter gaps, the emulated camera feed, and one end-to-end
// acquisition from an emulated GigE camera on loopback through AravisCamera.
#include "tiptrack/devices/aravis_camera.hpp"
#include "tiptrack/devices/camera_error.hpp"
#include "tiptrack/devices/camera_set.hpp"
#include "tiptrack/devices/emulated_camera_feed.hpp"
#include "tiptrack/devices/emulated_gige_camera.hpp"
#include "tiptrack/devices/frame_counter.hpp"
#include "tiptrack/devices/frame_set_assembler.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>

namespace tiptrack::devices {
namespace {

CameraFrame frame(int camera, std::int64_t t_ns) {
  CameraFrame f;
  f.camera = camera;
  f.t_ns = t_ns;
  f.width = f.height = 1;
  f.pixels = {static_cast<std::uint8_t>(camera)};
  return f;
}

TEST(FrameCounter, GvspIdsSkipZeroAndWrap) {
  FrameCounter c = FrameCounter::gvsp();
  EXPECT_EQ(c.observe(65533).newly_missing, 0u);
  EXPECT_EQ(c.observe(65534).newly_missing, 0u);
  EXPECT_EQ(c.observe(65535).newly_missing, 0u);
  EXPECT_EQ(c.observe(1).newly_missing, 0u);  // 65535 → 1: no zero in between
  EXPECT_EQ(c.observe(4).newly_missing, 2u);
  EXPECT_EQ(c.observe(4).newly_missing, 0u);
  EXPECT_EQ(c.repeats(), 1u);
  EXPECT_EQ(c.observe(30000).newly_missing, 30000u - 4u - 1u);  // under half the ids ahead: a gap
  EXPECT_EQ(c.late(), 0u);
}

TEST(FrameCounter, AnOlderIdIsLateNotAGapOfAlmostEveryId) {
  FrameCounter c = FrameCounter::gvsp();
  c.observe(65534);
  EXPECT_EQ(c.observe(2).newly_missing, 2u);  // 65535 and 1 missing, across the wrap
  const FrameCountChange back = c.observe(65535);  // one of them comes late: 65 532 ahead, i.e. 2 behind
  EXPECT_EQ(back.newly_missing, 0u);
  EXPECT_TRUE(back.recovered);
  EXPECT_FALSE(c.observe(65535).recovered);  // the same late frame again is a repeat
  EXPECT_EQ(c.repeats(), 1u);
  EXPECT_TRUE(c.observe(1).recovered);
  EXPECT_FALSE(c.observe(65534).recovered);  // seen before the gap: a repeat, never counted missing
  EXPECT_EQ(c.late(), 4u);
  EXPECT_EQ(c.repeats(), 2u);
  EXPECT_EQ(c.observe(3).newly_missing, 0u);  // the newest moves on from 2, not from the late ones
}

TEST(FrameCounter, AChangeAppliedToTheDroppedCountTakesALateFrameOff) {
  FrameCounter c = FrameCounter::gvsp();
  std::uint64_t dropped = c.observe(10).applied_to(0);
  dropped = c.observe(13).applied_to(dropped);  // 11 and 12 missing
  EXPECT_EQ(dropped, 2u);
  dropped = c.observe(12).applied_to(dropped);  // 12 came late
  EXPECT_EQ(dropped, 1u);
  const FrameCountChange late_only{0, true};
  EXPECT_EQ(late_only.applied_to(0), 0u);  // never below zero
}

TEST(FrameCounter, LateBeyondTheWindowCountsNothing) {
  FrameCounter c = FrameCounter::gvsp();
  c.observe(100);
  EXPECT_EQ(c.observe(300).newly_missing, 199u);
  const FrameCountChange old = c.observe(150);  // 150 behind: outside the remembered window
  EXPECT_EQ(old.newly_missing, 0u);
  EXPECT_FALSE(old.recovered);
  EXPECT_EQ(c.late(), 1u);
  EXPECT_TRUE(c.observe(300 - FrameCounter::kWindow + 1).recovered);  // the oldest position remembered
}

TEST(FrameCounter, V4l2SequenceStartsAtZero) {
  FrameCounter c = FrameCounter::v4l2();
  EXPECT_EQ(c.observe(0).newly_missing, 0u);
  EXPECT_EQ(c.observe(1).newly_missing, 0u);
  EXPECT_EQ(c.observe(5).newly_missing, 3u);
  EXPECT_TRUE(c.observe(3).recovered);
  const FrameCountChange before_first = c.observe(0xffffffffu);  // 2^32 − 6 ahead is 6 behind: late
  EXPECT_EQ(before_first.newly_missing, 0u);
  EXPECT_FALSE(before_first.recovered);  // older than the first id: never counted missing
  EXPECT_EQ(c.late(), 2u);
  EXPECT_EQ(c.repeats(), 1u);
  c.reset();
  EXPECT_EQ(c.observe(0xffffffffu).newly_missing, 0u);
  EXPECT_EQ(c.observe(1).newly_missing, 1u);  // across the wrap: 0 missing
  EXPECT_THROW(FrameCounter(1, false), std::invalid_argument);
}

TEST(FrameSetAssembler, AlignedFramesFormSetsWithTheirSkew) {
  FrameSetAssembler a(3, 1000);
  FrameSet set;
  a.push(frame(0, 100));
  a.push(frame(1, 600));
  EXPECT_FALSE(a.pop(&set));  // camera 2 missing
  a.push(frame(2, 1100));
  ASSERT_TRUE(a.pop(&set));
  EXPECT_EQ(set.skew_ns, 1000);  // exactly the bound is accepted
  ASSERT_EQ(set.frames.size(), 3u);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(set.frames[static_cast<std::size_t>(i)].camera, i);
  EXPECT_EQ(a.counters().frame_sets, 1u);
  EXPECT_EQ(a.counters().refused_for_skew, 0u);
}

TEST(FrameSetAssembler, SkewBeyondTheBoundIsRefusedCountedAndRealigned) {
  // 20 fps; camera 1 lost its frame at t = 50 ms: without realignment every later set would pair 50 with 100.
  const std::int64_t period = 50'000'000;
  FrameSetAssembler a(2, 1'000'000);
  a.push(frame(0, 0));
  a.push(frame(1, 0));
  a.push(frame(0, period));
  a.push(frame(0, 2 * period));
  a.push(frame(1, 2 * period));
  a.push(frame(0, 3 * period));
  a.push(frame(1, 3 * period));
  FrameSet set;
  ASSERT_TRUE(a.pop(&set));
  EXPECT_EQ(set.frames[0].t_ns, 0);
  ASSERT_TRUE(a.pop(&set));  // (50, 100) refused, camera 0's 50 ms frame discarded, then (100, 100)
  EXPECT_EQ(set.frames[0].t_ns, 2 * period);
  EXPECT_EQ(set.frames[1].t_ns, 2 * period);
  EXPECT_EQ(a.counters().refused_for_skew, 1u);
  EXPECT_EQ(a.counters().discarded_frames, 1u);
  ASSERT_TRUE(a.pop(&set));
  EXPECT_EQ(set.frames[1].t_ns, 3 * period);
  EXPECT_FALSE(a.pop(&set));
  EXPECT_EQ(a.counters().frame_sets, 3u);
}

TEST(FrameSetAssembler, FullQueueDiscardsItsOldestAndBadInputsThrow) {
  FrameSetAssembler a(2, 10, 2);
  a.push(frame(0, 0));
  a.push(frame(0, 100));
  a.push(frame(0, 200));  // overflows: 0 goes
  a.push(frame(1, 200));
  FrameSet set;
  ASSERT_TRUE(a.pop(&set));  // (100, 200) refused and realigned, then (200, 200)
  EXPECT_EQ(set.frames[0].t_ns, 200);
  EXPECT_EQ(a.counters().overflowed, 1u);
  EXPECT_EQ(a.counters().refused_for_skew, 1u);
  EXPECT_THROW(a.push(frame(2, 0)), std::invalid_argument);
  EXPECT_THROW(FrameSetAssembler(0, 1), std::invalid_argument);
  EXPECT_THROW(FrameSetAssembler(1, -1), std::invalid_argument);
}

TEST(EmulatedCameraFeed, EmitsOldestFirstWithFaultsAndCountsOverrunsAndStalls) {
  EmulatedCameraFeed feed(4, 2, 2);
  std::uint8_t image[8];
  for (int k = 0; k < 3; ++k) {
    for (std::uint8_t& p : image) p = static_cast<std::uint8_t>(10 * k);
    feed.publish(1000 * k, image, 4);
  }
  std::uint8_t out[12];
  feed.drop_frames(1);
  Emission e = feed.take(std::chrono::milliseconds(0), out, 4, 3);  // 4 x 2 image into a 4 x 3 region: padded
  ASSERT_TRUE(e.have_frame);
  EXPECT_EQ(e.t_ns, 1000);  // t = 0 was overrun
  EXPECT_EQ(e.packet_loss_ratio, 1.0);
  EXPECT_EQ(out[0], 10);
  EXPECT_EQ(out[11], 0);
  feed.lose_packets(0.25, 1);
  e = feed.take(std::chrono::milliseconds(0), out, 4, 2);
  EXPECT_EQ(e.t_ns, 2000);
  EXPECT_EQ(e.packet_loss_ratio, 0.25);
  e = feed.take(std::chrono::milliseconds(1), out, 4, 2);
  EXPECT_FALSE(e.have_frame);
  const FeedCounters c = feed.counters();
  EXPECT_EQ(c.published, 3u);
  EXPECT_EQ(c.overruns, 1u);
  EXPECT_EQ(c.fault_dropped, 1u);
  EXPECT_EQ(c.fault_lossy, 1u);
  EXPECT_EQ(c.stalls, 1u);
  EXPECT_THROW(feed.lose_packets(0.0, 1), std::invalid_argument);
  EXPECT_THROW(EmulatedCameraFeed(0, 1), std::invalid_argument);
}

/// Publishes a frame every `period` (wall) stamped k·period until stopped, with pixel value k % 200.
struct Publisher {
  explicit Publisher(EmulatedCameraFeed& feed, std::chrono::milliseconds period) : feed(feed), period(period) {
    thread = std::thread([this] {
      std::vector<std::uint8_t> image(static_cast<std::size_t>(this->feed.width() * this->feed.height()));
      for (std::int64_t k = 0; !stop; ++k) {
        std::fill(image.begin(), image.end(), static_cast<std::uint8_t>(k % 200));
        this->feed.publish(k * std::chrono::duration_cast<std::chrono::nanoseconds>(this->period).count(), image.data(),
                           static_cast<std::size_t>(this->feed.width()));
        std::this_thread::sleep_for(this->period);
      }
    });
  }
  ~Publisher() {
    stop = true;
    thread.join();
  }
  EmulatedCameraFeed& feed;
  std::chrono::milliseconds period;
  std::atomic<bool> stop{false};
  std::thread thread;
};

TEST(EmulatedGigeCamera, FramesReachAravisStampedWithPublishedTimeAndDropsAreCounted) {
  auto feed = std::make_shared<EmulatedCameraFeed>(32, 24);
  std::unique_ptr<EmulatedGigeCamera> server;
  try {
    server = std::make_unique<EmulatedGigeCamera>("127.0.0.1", "TTCXX0", feed);
  } catch (const CameraError& e) {
    GTEST_SKIP() << "no loopback GigE camera possible here: " << e.what();
  }
  Publisher publisher(*feed, std::chrono::milliseconds(20));
  std::vector<std::unique_ptr<CameraSource>> cameras;
  cameras.push_back(std::make_unique<AravisCamera>("127.0.0.1"));
  EXPECT_EQ(cameras[0]->identity().width, 32);
  EXPECT_EQ(cameras[0]->identity().protocol, "GigEVision");
  CameraSet set(std::move(cameras), 1'000'000);
  AcquisitionSettings settings;
  settings.frame_rate_hz = 100.0;  // faster than the publisher: emission follows the published frames
  set.start(settings);
  FrameSet frames;
  std::int64_t previous = -1;
  for (int k = 0; k < 6; ++k) {
    ASSERT_TRUE(set.read_frame_set(std::chrono::seconds(2), &frames));
    const CameraFrame& f = frames.frames[0];
    EXPECT_EQ(f.t_ns % 20'000'000, 0);  // a published instant
    EXPECT_GT(f.t_ns, previous);
    EXPECT_EQ(f.pixels[0], static_cast<std::uint8_t>((f.t_ns / 20'000'000) % 200));
    previous = f.t_ns;
  }
  const std::uint64_t dropped_before = set.camera_counters()[0].dropped;
  feed->drop_frames(2);
  for (int k = 0; k < 4; ++k) ASSERT_TRUE(set.read_frame_set(std::chrono::seconds(2), &frames));
  EXPECT_GE(set.camera_counters()[0].dropped, dropped_before + 2);
  set.stop();
}

}  // namespace
}  // namespace tiptrack::devices
