// Tests of the video timestamp sidecar (<video>.stamps.csv).
#include "deptrack/video/stamps.hpp"

#include <gtest/gtest.h>

#include <string>

#include "deptrack/core/error.hpp"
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

}  // namespace
}  // namespace deptrack
