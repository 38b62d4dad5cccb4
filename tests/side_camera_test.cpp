// The side camera's burst: which frames a trigger takes (before the start,
// after it, the cadence), the late trigger the live pipeline gives, the
// JPEGs against the pictures, and the camera on a real video file's source
// with its colour.
#include "deptrack/pipeline/side_camera.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "deptrack/core/error.hpp"
#include "deptrack/video/mjpeg_writer.hpp"
#include "deptrack/video/source.hpp"
#include "deptrack/video/stamps.hpp"
#include "support/support.hpp"

namespace deptrack::pipeline {
namespace {

constexpr double kRate = 30.0;
const TimeNs kT0 = FromSeconds(1.6e9);
TimeNs At(int i) { return kT0 + FromSeconds(i / kRate); }

// A picture that says its frame number: a bright bar whose position is i.
cv::Mat Picture(int i, int w = 64, int h = 48) {
  cv::Mat bgr(h, w, CV_8UC3, cv::Scalar(30, 60, 90));
  cv::rectangle(bgr, {i % w, 0, 2, h}, {250, 250, 250}, cv::FILLED);
  return bgr;
}

std::vector<std::int64_t> Indices(const SideBurst& b) {
  std::vector<std::int64_t> out;
  for (const auto& f : b.frames) out.push_back(f.index);
  return out;
}

SideCameraOptions Options(int frames, int before, int every, int slack) {
  SideCameraOptions o;
  o.frames = frames;
  o.frames_before = before;
  o.every = every;
  o.slack_frames = slack;
  return o;
}

TEST(SideFrameBuffer, TakesFramesBeforeAndAfterTheStartAtItsCadence) {
  SideFrameBuffer b(Options(6, 2, 2, 4));
  for (int i = 0; i <= 12; ++i) b.Add(i, At(i), Picture(i));
  // The trigger for a start at frame 10 comes two frames late (the
  // pipeline's latency): 8 and 10 from before, then every 2nd after.
  b.Trigger(At(10));
  EXPECT_FALSE(b.complete());
  for (int i = 13; i <= 30; ++i) b.Add(i, At(i), Picture(i));
  EXPECT_TRUE(b.complete());
  const auto burst = b.Take();
  ASSERT_TRUE(burst);
  EXPECT_EQ(Indices(*burst), (std::vector<std::int64_t>{8, 10, 12, 14, 16, 18}));
  EXPECT_EQ(burst->trigger_t, At(10));
  EXPECT_EQ(burst->wanted, 6);
  EXPECT_EQ(burst->camera, "side");
  for (const auto& f : burst->frames) EXPECT_EQ(f.t, At(static_cast<int>(f.index)));
  EXPECT_FALSE(b.Take());  // taken
  // What is kept is bounded: frames_before × every + slack (+ the newest).
  EXPECT_EQ(b.buffered(), 2u * 2u + 4u + 1u);
}

TEST(SideFrameBuffer, EachJpegIsItsFramesPicture) {
  SideFrameBuffer b(Options(4, 2, 1, 2));
  for (int i = 0; i < 8; ++i) b.Add(i, At(i), Picture(i));
  b.Trigger(At(5));
  const auto burst = b.Take();
  ASSERT_TRUE(burst);
  ASSERT_EQ(Indices(*burst), (std::vector<std::int64_t>{4, 5, 6, 7}));
  for (const auto& f : burst->frames) {
    const cv::Mat decoded = cv::imdecode(f.jpeg, cv::IMREAD_COLOR);
    ASSERT_EQ(decoded.size(), cv::Size(64, 48));
    cv::Mat diff;
    cv::absdiff(decoded, Picture(static_cast<int>(f.index)), diff);
    EXPECT_LT(cv::mean(diff)[0], 4.0) << f.index;
    // and not its neighbour's
    cv::absdiff(decoded, Picture(static_cast<int>(f.index) + 3), diff);
    EXPECT_GT(cv::mean(diff)[0], 4.0) << f.index;
  }
}

TEST(SideFrameBuffer, ATriggerBeforeAnyFrameOrAfterAllOfThemTakesWhatThereIs) {
  // Nothing buffered yet (the side camera came up late): the burst starts
  // with the first frame after the start.
  SideFrameBuffer late(Options(3, 2, 3, 0));
  late.Trigger(At(0));
  for (int i = 1; i <= 20; ++i) late.Add(i, At(i), Picture(i));
  EXPECT_EQ(Indices(*late.Take()), (std::vector<std::int64_t>{1, 4, 7}));
  // The camera stopped delivering: only the frames before, not complete.
  SideFrameBuffer stopped(Options(5, 2, 1, 0));
  for (int i = 0; i < 4; ++i) stopped.Add(i, At(i), Picture(i));
  stopped.Trigger(At(10));
  EXPECT_FALSE(stopped.complete());
  EXPECT_EQ(Indices(*stopped.Take()), (std::vector<std::int64_t>{2, 3}));
  // A new trigger replaces a burst not taken (its departure was dropped),
  // and the clock offset puts the camera's stamps on the pipeline's time.
  auto o = Options(2, 1, 1, 5);
  o.clock_offset_s = 1.0;
  SideFrameBuffer replaced(o);
  for (int i = 0; i < 6; ++i) replaced.Add(i, At(i), Picture(i));
  replaced.Trigger(At(30 + 1));  // frame 1 + 1 s
  replaced.Trigger(At(30 + 3));
  const auto burst = replaced.Take();
  EXPECT_EQ(Indices(*burst), (std::vector<std::int64_t>{3, 4}));
  EXPECT_EQ(burst->frames[0].t, At(3) + FromSeconds(1.0));
}

TEST(SideFrameBuffer, InvalidOptionsNameTheField) {
  const auto why = [](SideCameraOptions o) {
    try {
      SideFrameBuffer b(o);
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(why(Options(0, 0, 1, 0)).find("frames"), std::string::npos);
  EXPECT_NE(why(Options(5, 6, 1, 0)).find("frames_before"), std::string::npos);
  EXPECT_NE(why(Options(5, 1, 0, 0)).find("every"), std::string::npos);
  auto q = Options(5, 1, 1, 0);
  q.jpeg_quality = 101;
  EXPECT_NE(why(q).find("jpeg_quality"), std::string::npos);
  EXPECT_EQ(why(Options(5, 1, 1, 0)), "");
}

// The thread on a real MJPEG file's source, asked for colour: the burst's
// JPEGs are the file's colour pictures.
TEST(SideCamera, RecordsAColourBurstFromARealVideoSource) {
  testing::TempDir dir;
  const std::string path = (dir.path() / "side.avi").string();
  constexpr int kFrames = 40;
  {
    video::MjpegAviWriter w(path, {64, 48}, kRate, 95);
    for (int i = 0; i < kFrames; ++i) w.Write(Picture(i));
    w.Close();
    std::vector<video::FrameStamp> stamps;
    for (int i = 0; i < kFrames; ++i) stamps.push_back({i, At(i), std::nullopt});
    video::WriteFrameStamps(video::StampsPathFor(path), stamps, TimeBase::kUnixEpoch);
  }
  video::VideoFileOptions vo;
  vo.keep_color = true;
  SideCamera cam(video::OpenVideoFile(path, vo), Options(8, 3, 2, kFrames));
  cam.Start();
  // The file ends at once; with the whole file buffered, a trigger at frame
  // 20 has its frames before and after.
  cam.WaitComplete(std::chrono::milliseconds(10000));  // returns when the file has ended
  cam.Trigger(At(20));
  EXPECT_TRUE(cam.WaitComplete(std::chrono::milliseconds(100)));
  const auto burst = cam.Take();
  cam.Stop();
  EXPECT_EQ(cam.error(), "");
  ASSERT_TRUE(burst);
  EXPECT_EQ(Indices(*burst), (std::vector<std::int64_t>{16, 18, 20, 22, 24, 26, 28, 30}));
  for (const auto& f : burst->frames) {
    const cv::Mat decoded = cv::imdecode(f.jpeg, cv::IMREAD_COLOR);
    ASSERT_EQ(decoded.type(), CV_8UC3);
    cv::Mat diff;
    cv::absdiff(decoded, Picture(static_cast<int>(f.index)), diff);
    EXPECT_LT(cv::mean(diff)[0], 6.0) << f.index;
    // Colour, not grey: the background's channels differ.
    const cv::Scalar bg = cv::mean(decoded(cv::Rect(40, 0, 20, 48)));
    EXPECT_GT(bg[2] - bg[0], 40.0) << f.index;
  }
}

}  // namespace
}  // namespace deptrack::pipeline
