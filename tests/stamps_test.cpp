// Tests of the video timestamp sidecar (<video>.stamps.csv).
#include "deptrack/video/stamps.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <opencv2/videoio.hpp>
#include <random>
#include <string>

#include "deptrack/core/error.hpp"
#include "deptrack/video/arrival_clock.hpp"
#include "deptrack/video/source.hpp"
#include "support/support.hpp"

namespace deptrack {
namespace {

using testing::TempDir;

std::string ErrorOf(const std::string& path) {
  try {
    video::ReadFrameStamps(path);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(Stamps, PathIsTheVideoPathPlusSuffix) {
  EXPECT_EQ(video::StampsPathFor("out/departure_master.avi"),
            "out/departure_master.avi.stamps.csv");
}

TEST(Stamps, RoundTripsWithAndWithoutTruth) {
  TempDir dir;
  const TimeNs t0 = FromSeconds(1374838153.25);
  std::vector<video::FrameStamp> plain, truth;
  for (int k = 0; k < 5; ++k) {
    // A dropped frame (3) leaves a gap in the numbers, not a row.
    const std::int64_t frame = k < 3 ? k : k + 1;
    const TimeNs t = t0 + frame * (kNsPerSecond / 15) + 7;  // odd nanoseconds survive
    plain.push_back({frame, t, std::nullopt});
    video::StampTruth st;
    if (k >= 2) st = {true, 300.125 + k, 440.5 - k, 120.25 * k, k != 3};  // 3: cut by the edge
    truth.push_back({frame, t, st});
  }
  for (const auto& [name, stamps] : {std::pair{"plain", plain}, std::pair{"truth", truth}}) {
    const auto path = (dir.path() / (std::string(name) + ".csv")).string();
    video::WriteFrameStamps(path, stamps, TimeBase::kUnixEpoch);
    TimeBase base = TimeBase::kTimeOfDay;
    const auto back = video::ReadFrameStamps(path, &base);
    EXPECT_EQ(base, TimeBase::kUnixEpoch);
    EXPECT_TRUE(back.rejected.empty());
    ASSERT_EQ(back.value.size(), stamps.size());
    for (size_t i = 0; i < stamps.size(); ++i) {
      EXPECT_EQ(back.value[i].frame, stamps[i].frame);
      EXPECT_EQ(back.value[i].utc, stamps[i].utc);
      ASSERT_EQ(back.value[i].truth.has_value(), stamps[i].truth.has_value());
      if (!stamps[i].truth) continue;
      EXPECT_EQ(back.value[i].truth->visible, stamps[i].truth->visible);
      EXPECT_NEAR(back.value[i].truth->u_px, stamps[i].truth->u_px, 1e-9);
      EXPECT_NEAR(back.value[i].truth->v_px, stamps[i].truth->v_px, 1e-9);
      EXPECT_NEAR(back.value[i].truth->area_px, stamps[i].truth->area_px, 1e-9);
      if (stamps[i].truth->visible) {
        EXPECT_EQ(back.value[i].truth->whole, stamps[i].truth->whole);
      }
    }
  }
  EXPECT_EQ(testing::ReadFile((dir.path() / "plain.csv").string()).substr(0, 10), "frame,utc\n");
}

TEST(Stamps, MissingFileSaysAVideoNeedsASidecar) {
  const std::string msg = ErrorOf("/nonexistent/clip.avi.stamps.csv");
  EXPECT_NE(msg.find("/nonexistent/clip.avi.stamps.csv: timestamp sidecar not found"),
            std::string::npos)
      << msg;
  EXPECT_NE(msg.find("<video>.stamps.csv"), std::string::npos) << msg;
}

TEST(Stamps, NonIncreasingStampsAreRefusedNamingTheLine) {
  TempDir dir;
  const auto path = dir.Write("s.csv",
                              "frame,utc\n"
                              "0,2013-07-26T11:29:13.000Z\n"
                              "1,2013-07-26T11:29:13.066Z\n"
                              "2,2013-07-26T11:29:13.066Z\n");
  const std::string msg = ErrorOf(path);
  EXPECT_NE(msg.find(path + ":4:"), std::string::npos) << msg;
  EXPECT_NE(msg.find("strictly increasing"), std::string::npos) << msg;
  EXPECT_NE(msg.find("line 3"), std::string::npos) << msg;
}

TEST(Stamps, NonIncreasingFramesAreRefusedNamingTheLine) {
  TempDir dir;
  const auto path = dir.Write("s.csv",
                              "frame,utc\n"
                              "# a comment\n"
                              "5,11:29:13.000\n"
                              "4,11:29:13.100\n");
  const std::string msg = ErrorOf(path);
  EXPECT_NE(msg.find(path + ":4: frame 4 does not increase"), std::string::npos) << msg;
}

TEST(Stamps, BadRowsAreNamedByLineAndTheRestIsKept) {
  TempDir dir;
  const auto path = dir.Write("s.csv",
                              "frame,utc,visible,u_true_px,v_true_px,area_true_px\n"
                              "0,2013-07-26T11:29:13.000Z,0,,,\n"
                              "1,0.4786,0,,,\n"
                              "2,2013-07-26T11:29:13.133Z,1,12.5,,3\n"
                              "x,2013-07-26T11:29:13.200Z,0,,,\n"
                              "4,2013-07-26T11:29:13.266Z,2,,,\n"
                              "5,2013-07-26T11:29:13.333Z,1,10.5,20.25,3\n");
  const auto r = video::ReadFrameStamps(path);
  ASSERT_EQ(r.value.size(), 2u);
  EXPECT_EQ(r.value[0].frame, 0);
  EXPECT_FALSE(r.value[0].truth->visible);
  EXPECT_EQ(r.value[1].frame, 5);
  EXPECT_TRUE(r.value[1].truth->visible);
  EXPECT_DOUBLE_EQ(r.value[1].truth->v_px, 20.25);
  ASSERT_EQ(r.rejected.size(), 4u);
  const int lines[] = {3, 4, 5, 6};
  for (size_t i = 0; i < 4; ++i) {
    EXPECT_EQ(r.rejected[i].line, lines[i]);
    EXPECT_EQ(r.rejected[i].str().rfind(path + ":" + std::to_string(lines[i]) + ":", 0), 0u)
        << r.rejected[i].str();
  }
}

TEST(Stamps, HeaderMustNameFrameAndUtc) {
  TempDir dir;
  EXPECT_NE(ErrorOf(dir.Write("a.csv", "index,utc\n0,11:00:00\n")).find("'frame'"),
            std::string::npos);
  EXPECT_NE(ErrorOf(dir.Write("b.csv", "")).find("empty file"), std::string::npos);
  EXPECT_NE(ErrorOf(dir.Write("c.csv", "frame,utc,visible\n")).find("truth columns"),
            std::string::npos);
}

constexpr char kBom[] = "\xEF\xBB\xBF";

std::string ParseError(const std::string& text) {
  try {
    video::ParseFrameStamps(text, "v.stamps.csv");
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(Stamps, TextEntryPointSkipsAByteOrderMark) {
  TimeBase base = TimeBase::kTimeOfDay;
  const auto r = video::ParseFrameStamps(std::string(kBom) +
                                             "frame,utc\n0,2013-07-26T11:29:13Z\n"
                                             "1,2013-07-26T11:29:13.066666667Z\n",
                                         "v.stamps.csv", &base);
  EXPECT_TRUE(r.rejected.empty());
  ASSERT_EQ(r.value.size(), 2u);
  EXPECT_EQ(base, TimeBase::kUnixEpoch);
  EXPECT_EQ(r.value[1].utc - r.value[0].utc, 66'666'667);
}

TEST(Stamps, AGapOfMoreThanAMinuteIsRefusedNamingTheLine) {
  const std::string msg = ParseError(
      "frame,utc\n"
      "0,11:29:13.000\n"
      "1,11:29:13.066\n"
      "2,11:30:13.067\n");  // 60.001 s later
  EXPECT_NE(msg.find("v.stamps.csv:4:"), std::string::npos) << msg;
  EXPECT_NE(msg.find("60.001 s after"), std::string::npos) << msg;
  EXPECT_NE(msg.find("line 3"), std::string::npos) << msg;
  // Exactly the limit is still a recording (a camera that paused).
  EXPECT_EQ(ParseError("frame,utc\n0,11:29:13\n1,11:30:13\n"), "");
}

TEST(Stamps, ADayJumpIsRefused) {
  const std::string msg = ParseError(
      "frame,utc\n"
      "0,2013-07-26T11:29:13.000Z\n"
      "1,2013-07-27T11:29:13.066Z\n");
  EXPECT_NE(msg.find("v.stamps.csv:3:"), std::string::npos) << msg;
  EXPECT_NE(msg.find("clock jump"), std::string::npos) << msg;
}

TEST(Stamps, OutOfRangeCellsAreRejectedNamingTheColumn) {
  const auto r = video::ParseFrameStamps(
      "frame,utc,visible,u_true_px,v_true_px,area_true_px\n"
      "0,11:29:13.000,1,320,240,100\n"
      "1,11:29:13.066,1,1e300,240,100\n"  // line 3: u
      "2,11:29:13.133,1,320,240,-1\n"     // line 4: area
      "1e17,11:29:13.2,0,,,\n"            // line 5: frame beyond 9e15
      "3,23:59:60,0,,,\n"                 // line 6: leap second without a date
      "4,11:29:13.266,0,,,\n",
      "v.stamps.csv");
  ASSERT_EQ(r.value.size(), 2u);
  ASSERT_EQ(r.rejected.size(), 4u);
  EXPECT_EQ(r.rejected[0].line, 3);
  EXPECT_NE(r.rejected[0].message.find("column 4 (u_true_px)"), std::string::npos)
      << r.rejected[0].str();
  EXPECT_EQ(r.rejected[1].line, 4);
  EXPECT_NE(r.rejected[1].message.find("column 6 (area_true_px)"), std::string::npos)
      << r.rejected[1].str();
  EXPECT_EQ(r.rejected[2].line, 5);
  EXPECT_NE(r.rejected[2].message.find("column 1 (frame)"), std::string::npos)
      << r.rejected[2].str();
  EXPECT_EQ(r.rejected[3].line, 6);
  EXPECT_NE(r.rejected[3].message.find("column 2 (utc)"), std::string::npos) << r.rejected[3].str();
}

TEST(Stamps, ADirectoryIsNotASidecar) {
  TempDir dir;
  EXPECT_THROW(video::ReadFrameStamps(dir.path().string()), InputError);
}

// A 5-frame MJPEG AVI, and sidecars with 4, 5 and 6 stamps for it.
class VideoFrameCount : public ::testing::Test {
 protected:
  void SetUp() override {
    video_ = (dir_.path() / "clip.avi").string();
    cv::VideoWriter w(video_, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 15, {64, 48});
    ASSERT_TRUE(w.isOpened());
    for (int i = 0; i < 5; ++i) w.write(cv::Mat(48, 64, CV_8UC3, cv::Scalar(40 * i, 100, 200)));
  }
  std::string Sidecar(int n) {
    std::string text = "frame,utc\n";
    for (int i = 0; i < n; ++i) text += fmt::format("{},11:29:13.{:03d}\n", i, 100 * i);
    return dir_.Write(fmt::format("s{}.csv", n), text);
  }
  std::string OpenError(const std::string& stamps) {
    video::VideoFileOptions o;
    o.stamps_path = stamps;
    try {
      video::OpenVideoFile(video_, o);
    } catch (const InputError& e) {
      return e.what();
    }
    return "";
  }
  TempDir dir_;
  std::string video_;
};

TEST_F(VideoFrameCount, MatchingSidecarOpens) {
  video::VideoFileOptions o;
  o.stamps_path = Sidecar(5);
  const auto source = video::OpenVideoFile(video_, o);
  EXPECT_EQ(source->expected_frames(), 5);
  int n = 0;
  while (source->Next()) ++n;
  EXPECT_EQ(n, 5);
}

TEST_F(VideoFrameCount, FewerStampsThanFramesNamesBothFilesAndCounts) {
  const auto stamps = Sidecar(4);
  const std::string msg = OpenError(stamps);
  EXPECT_NE(msg.find(stamps + ": 4 frame stamps"), std::string::npos) << msg;
  EXPECT_NE(msg.find(video_ + " has 5 frames"), std::string::npos) << msg;
  EXPECT_NE(msg.find("too few"), std::string::npos) << msg;
}

TEST_F(VideoFrameCount, MoreStampsThanFramesNamesBothFilesAndCounts) {
  const auto stamps = Sidecar(6);
  const std::string msg = OpenError(stamps);
  EXPECT_NE(msg.find(stamps + ": 6 frame stamps"), std::string::npos) << msg;
  EXPECT_NE(msg.find(video_ + " has 5 frames"), std::string::npos) << msg;
  EXPECT_NE(msg.find("too many"), std::string::npos) << msg;
}

// ---------------------------------------------------------------------------
// The arrival clock: a live camera's stamps without a stream clock.

// A camera's pictures: captured every period from t0 (skipping the listed
// slots), each arriving after a delay drawn by `delay` (ns, >= 0).
struct Arrivals {
  std::vector<TimeNs> capture, arrival;
};
template <typename Delay>
Arrivals Camera(double fps, double seconds, Delay delay, std::vector<int> skipped = {},
                double drift = 0.0) {
  Arrivals a;
  const TimeNs t0 = 1'700'000'000 * kNsPerSecond;
  const double period_ns = 1e9 / fps * (1 + drift);
  const int n = static_cast<int>(seconds * fps);
  for (int k = 0; k < n; ++k) {
    if (std::find(skipped.begin(), skipped.end(), k) != skipped.end()) continue;
    const TimeNs c = t0 + static_cast<TimeNs>(k * period_ns);
    a.capture.push_back(c);
    a.arrival.push_back(c + delay(k));
  }
  // A reader delivers pictures in the order they came, each after the last.
  for (std::size_t i = 1; i < a.arrival.size(); ++i)
    a.arrival[i] = std::max(a.arrival[i], a.arrival[i - 1] + 1'000'000);
  return a;
}

// The stamps' error against capture + the smallest delay (what the clock
// can know), over the pictures after the first `skip_first`: RMS and
// worst, ms; the stamps must increase and never be after the arrival.
struct StampError {
  double rms_ms = 0, worst_ms = 0;
};
StampError Error(const Arrivals& a, video::ArrivalClock& clock, std::size_t skip_first,
                 TimeNs floor_delay) {
  double sum2 = 0, worst = 0;
  std::size_t n = 0;
  TimeNs last = 0;
  for (std::size_t i = 0; i < a.arrival.size(); ++i) {
    const TimeNs s = clock.Stamp(a.arrival[i]);
    EXPECT_GT(s, last) << i;
    EXPECT_LE(s, a.arrival[i]) << i;
    last = s;
    if (i < skip_first) continue;
    const double e = static_cast<double>(s - (a.capture[i] + floor_delay)) / 1e6;
    sum2 += e * e;
    worst = std::max(worst, std::abs(e));
    ++n;
  }
  return {std::sqrt(sum2 / static_cast<double>(n)), worst};
}

// Network jitter: an exponential delay of mean 20 ms on top of 30 ms. The
// raw arrival is 20 ms RMS off its mean; the clock is within a millisecond
// or two of capture + the 30 ms floor, and its period is the camera's.
TEST(ArrivalClock, TakesTheJitterOutOfTheArrivals) {
  std::mt19937 rng(3);
  std::exponential_distribution<double> jitter(1.0 / 20e6);
  const auto a = Camera(25, 60, [&](int) { return 30'000'000 + static_cast<TimeNs>(jitter(rng)); });
  video::ArrivalClock clock;
  const StampError e = Error(a, clock, 100, 30'000'000);
  EXPECT_LT(e.rms_ms, 2.0);
  EXPECT_LT(e.worst_ms, 6.0);
  EXPECT_NEAR(clock.period_s(), 0.040, 0.0002);
  EXPECT_EQ(clock.skipped(), 0);
}

// A reader that stalls for 0.6 s every 5 s, then takes the waiting
// pictures one after the other: stamped on the grid, not in a bunch.
TEST(ArrivalClock, PicturesCollectedInABurstAreNotStampedInABunch) {
  std::mt19937 rng(5);
  std::uniform_int_distribution<TimeNs> small(0, 3'000'000);
  const auto a = Camera(30, 60, [&](int k) {
    const double t = k / 30.0;
    const double into = std::fmod(t, 5.0);
    // Pictures captured during the stall wait for its end.
    const TimeNs wait = into < 0.6 ? static_cast<TimeNs>((0.6 - into) * 1e9) : 0;
    return 10'000'000 + wait + small(rng);
  });
  video::ArrivalClock clock;
  const StampError e = Error(a, clock, 60, 10'000'000);
  EXPECT_LT(e.worst_ms, 5.0);
  EXPECT_LT(e.rms_ms, 2.0);
  EXPECT_EQ(clock.skipped(), 0);
}

// A camera that now and then does not send a picture: the slots move on
// by the pictures missed; only the pictures of the half second before the
// skip is found are stamped up to a period early.
TEST(ArrivalClock, PicturesTheCameraSkippedMoveTheSlotsOn) {
  std::mt19937 rng(7);
  std::uniform_int_distribution<TimeNs> small(0, 4'000'000);
  const std::vector<int> skips = {200, 401, 402, 700};
  const auto a = Camera(
      25, 40, [&](int) { return 20'000'000 + small(rng); }, skips);
  video::ArrivalClock clock;
  std::size_t late_window = 0;
  double worst_outside = 0;
  for (std::size_t i = 0; i < a.arrival.size(); ++i) {
    const TimeNs s = clock.Stamp(a.arrival[i]);
    const double e = static_cast<double>(s - (a.capture[i] + 20'000'000)) / 1e6;
    if (i < 50) continue;
    if (std::abs(e) > 5.0) {
      ++late_window;
      EXPECT_GT(e, -2 * 40.0 - 5) << i;  // at most the periods skipped early
    } else {
      worst_outside = std::max(worst_outside, std::abs(e));
    }
  }
  EXPECT_EQ(clock.skipped(), 4);
  EXPECT_LE(late_window, 3u * 14u);  // three skips found, each within 0.5 s + a picture
  EXPECT_LT(worst_outside, 5.0);
}

// A camera whose clock runs 0.1 % fast over ten minutes, and a reconnect:
// the period follows the camera's, and the new connection's grid is its own.
TEST(ArrivalClock, FollowsTheCamerasRateAndStartsAfreshAfterAReconnect) {
  std::mt19937 rng(11);
  std::uniform_int_distribution<TimeNs> small(0, 5'000'000);
  const auto a = Camera(
      15, 600, [&](int) { return 40'000'000 + small(rng); }, {}, -0.001);
  video::ArrivalClock clock;
  const StampError e = Error(a, clock, 60, 40'000'000);
  EXPECT_LT(e.worst_ms, 5.0);
  EXPECT_NEAR(clock.period_s(), 1.0 / 15 * 0.999, 1e-5);
  clock.Reset();
  // The same camera 1.234 s later (a fraction of a period off the old grid).
  Arrivals b = a;
  for (auto* v : {&b.capture, &b.arrival})
    for (auto& t : *v) t += 601'234'000'000;
  const StampError after = Error(b, clock, 60, 40'000'000);
  EXPECT_LT(after.worst_ms, 5.0);
}

}  // namespace
}  // namespace deptrack
