// Tests of time parsing and the track / truth CSV readers: formats, round
// trips and every kind of bad input named in the issue.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <limits>
#include <string>
#include <string_view>
#include <vector>

#include "deptrack/analysis/evaluate.hpp"
#include "deptrack/core/time.hpp"
#include "deptrack/io/dissertation_csv.hpp"
#include "deptrack/io/tracks.hpp"
#include "support/support.hpp"

namespace deptrack {
namespace {

using testing::TempDir;

TEST(Time, ParsesTimeOfDayForms) {
  const auto a = ParseUtc("11:29:13");
  ASSERT_TRUE(a);
  EXPECT_EQ(a->base, TimeBase::kTimeOfDay);
  EXPECT_EQ(a->t, (11 * 3600 + 29 * 60 + 13) * kNsPerSecond);
  const auto b = ParseUtc("112913.250");
  ASSERT_TRUE(b);
  EXPECT_EQ(b->t, a->t + 250'000'000);
  const auto c = ParseUtc("11:29:13.123456789");
  ASSERT_TRUE(c);
  EXPECT_EQ(c->t, a->t + 123'456'789);
}

TEST(Time, ParsesIsoDates) {
  const auto t = ParseUtc("2013-07-26T11:29:13.2Z");
  ASSERT_TRUE(t);
  EXPECT_EQ(t->base, TimeBase::kUnixEpoch);
  // 2013-07-26 is day 15912 since 1970-01-01.
  EXPECT_EQ(t->t, 15912 * kNsPerDay + (11 * 3600 + 29 * 60 + 13) * kNsPerSecond + 200'000'000);
  EXPECT_EQ(ParseUtc("2013-07-26 11:29:13.2")->t, t->t);
}

TEST(Time, RejectsMalformed) {
  for (const char* bad : {"", "0.47863", "24:00:00", "11:60:00", "1129", "11:29", "11:29:13.",
                          "2013-02-30T00:00:00Z", "11:29:13x", "abc"}) {
    EXPECT_FALSE(ParseUtc(bad)) << bad;
  }
}

TEST(Time, FormatParseRoundTripIsExact) {
  for (TimeNs t : {TimeNs{0}, TimeNs{1'234'567'891'234'567'890}, TimeNs{86'399'999'999'999}}) {
    EXPECT_EQ(ParseUtc(FormatUtc(t, TimeBase::kUnixEpoch))->t, t);
  }
  const TimeNs tod = 41'353'123'456'789;
  EXPECT_EQ(ParseUtc(FormatUtc(tod, TimeBase::kTimeOfDay))->t, tod);
}

TEST(Track2dCsv, WriteReadRoundTrip) {
  TempDir dir;
  io::Track2d track;
  track.camera = "master";
  track.base = TimeBase::kUnixEpoch;
  for (int i = 0; i < 5; ++i) {
    io::Observation2d o;
    o.t = 1'400'000'000 * kNsPerSecond + i * 33'333'333;
    o.frame = i;
    o.px = {100.25 + i, 200.5 - i};
    o.area_px = 40 + i;
    o.state = i == 3 ? io::DetectionState::kCoasting : io::DetectionState::kDetected;
    track.obs.push_back(o);
  }
  const auto path = (dir.path() / "t.csv").string();
  io::WriteTrack2dCsv(path, track);
  const auto back = io::ReadTrack2dCsv(path, "master");
  EXPECT_TRUE(back.rejected.empty());
  ASSERT_EQ(back.value.obs.size(), 5u);
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(back.value.obs[i].t, track.obs[i].t);
    EXPECT_EQ(back.value.obs[i].frame, i);
    EXPECT_NEAR(back.value.obs[i].px.x(), track.obs[i].px.x(), 1e-4);
    EXPECT_EQ(back.value.obs[i].state, track.obs[i].state);
  }
}

TEST(Track2dCsv, SeveralHypothesesOfOneCameraShareStampsAndKeepTheirIds) {
  TempDir dir;
  io::Track2d track;
  track.camera = "master";
  for (int i = 0; i < 4; ++i) {
    io::Observation2d o;
    o.t = 1'400'000'000 * kNsPerSecond + (i / 2) * 33'333'333;  // two per stamp
    o.frame = i / 2;
    o.px = {100.0 + 50 * (i % 2), 200.0};
    o.track = i % 2;
    o.fused = i % 2 == 0 ? 1 : 0;
    track.obs.push_back(o);
  }
  const auto path = (dir.path() / "t.csv").string();
  io::WriteTrack2dCsv(path, track);
  const auto back = io::ReadTrack2dCsv(path, "master");
  EXPECT_TRUE(back.rejected.empty());
  ASSERT_EQ(back.value.obs.size(), 4u);
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(back.value.obs[i].track, i % 2);
    EXPECT_EQ(back.value.obs[i].fused, i % 2 == 0 ? 1 : 0);
    EXPECT_EQ(back.value.obs[i].px.x(), 100.0 + 50 * (i % 2));
  }
  // Without the columns: not known. A bad cell names its column and line.
  const auto bad = dir.Write("b.csv",
                             "utc,frame,u_px,v_px,area_px,state,sigma_px,track,fused\n"
                             "11:29:13.000,1,100,200,30,detected,,0,1\n"
                             "11:29:13.000,1,150,200,30,detected,,1,0\n"
                             "11:29:13.000,1,160,200,30,detected,,1,0\n"  // same stamp and id
                             "11:29:13.033,2,101,200,30,detected,,0.5,1\n"
                             "11:29:13.066,3,102,200,30,detected,,0,yes\n");
  const auto r = io::ReadTrack2dCsv(bad, "m");
  ASSERT_EQ(r.value.obs.size(), 2u);
  ASSERT_EQ(r.rejected.size(), 3u);
  EXPECT_EQ(r.rejected[0].line, 5);
  EXPECT_NE(r.rejected[0].message.find("track"), std::string::npos) << r.rejected[0].str();
  EXPECT_EQ(r.rejected[1].line, 6);
  EXPECT_NE(r.rejected[1].message.find("fused"), std::string::npos) << r.rejected[1].str();
  EXPECT_EQ(r.rejected[2].line, 4);
  EXPECT_NE(r.rejected[2].message.find("duplicate"), std::string::npos) << r.rejected[2].str();
}

TEST(Track2dCsv, BadRowsAreNamedAndTheRestKept) {
  TempDir dir;
  const auto path = dir.Write("t.csv",
                              "utc,frame,u_px,v_px,area_px\n"
                              "11:29:13.000,1,100,200,30\n"
                              "0.47863,2,101,201,30\n"  // day fraction
                              "11:29:13.066,3,102\n"    // missing columns
                              "11:29:13.100,4,abc,203,30\n"
                              "11:29:13.000,5,100,200,30\n"  // duplicate stamp
                              "11:29:13.133,6,104,204,30\n");
  const auto r = io::ReadTrack2dCsv(path, "m");
  ASSERT_EQ(r.value.obs.size(), 2u);
  ASSERT_EQ(r.rejected.size(), 4u);
  EXPECT_EQ(r.rejected[0].line, 3);
  EXPECT_NE(r.rejected[0].message.find("day fraction"), std::string::npos) << r.rejected[0].str();
  EXPECT_NE(r.rejected[0].message.find("11:29"), std::string::npos) << r.rejected[0].str();
  EXPECT_EQ(r.rejected[1].line, 4);
  EXPECT_EQ(r.rejected[2].line, 5);
  EXPECT_NE(r.rejected[2].message.find("u_px"), std::string::npos);
  EXPECT_EQ(r.rejected[3].line, 6);
  EXPECT_NE(r.rejected[3].str().find(path + ":6:"), std::string::npos);
}

TEST(Track2dCsv, MissingHeaderColumnAndEmptyFileThrowNamingTheFile) {
  TempDir dir;
  const auto a = dir.Write("a.csv", "utc,frame,u_px,area_px\n11:00:00,1,2,3\n");
  try {
    io::ReadTrack2dCsv(a, "m");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("a.csv:1"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("v_px"), std::string::npos);
  }
  EXPECT_THROW(io::ReadTrack2dCsv(dir.Write("e.csv", ""), "m"), InputError);
  EXPECT_THROW(io::ReadTrack2dCsv((dir.path() / "missing.csv").string(), "m"), InputError);
}

TEST(Track2dCsv, MixedTimeBasesRejectedPerLine) {
  TempDir dir;
  const auto p = dir.Write("m.csv",
                           "utc,frame,u_px,v_px,area_px\n"
                           "2013-07-26T11:29:13Z,1,1,1,10\n"
                           "11:29:14,2,1,1,10\n");
  const auto r = io::ReadTrack2dCsv(p, "m");
  EXPECT_EQ(r.value.obs.size(), 1u);
  ASSERT_EQ(r.rejected.size(), 1u);
  EXPECT_EQ(r.rejected[0].line, 3);
}

TEST(DissertationCsv, ReadsBothCamerasAndNoDetectionRows) {
  TempDir dir;
  const auto path = dir.Write("diss.csv",
                              "Remote X,Remote Y,Remote Area,Master X,Master Y,Master Area,UTC\n"
                              "310.5,420.25,55,330.75,430.5,61,11:29:13\n"
                              "320,240,0,331.5,429.75,60,11:29:13.200\n"
                              "312,419,54,320,240,0,112913.400\n"
                              "313,418,53,333,428,59,0.478622685\n"
                              "314,417\n");
  const auto r = io::ReadDissertationCsv(path);
  ASSERT_EQ(r.value.master.obs.size(), 3u);
  ASSERT_EQ(r.value.remote.obs.size(), 3u);
  EXPECT_EQ(r.value.master.base, TimeBase::kTimeOfDay);
  EXPECT_DOUBLE_EQ(r.value.remote.obs[0].px.x(), 310.5);
  EXPECT_DOUBLE_EQ(r.value.master.obs[0].px.y(), 430.5);
  EXPECT_EQ(r.value.remote.obs[1].state, io::DetectionState::kNone);
  EXPECT_EQ(r.value.master.obs[1].state, io::DetectionState::kDetected);
  EXPECT_EQ(r.value.master.obs[2].state, io::DetectionState::kNone);
  EXPECT_EQ(r.value.master.obs[2].t - r.value.master.obs[0].t, 400'000'000);
  ASSERT_EQ(r.rejected.size(), 2u);
  EXPECT_EQ(r.rejected[0].line, 5);
  EXPECT_NE(r.rejected[0].message.find("day fraction"), std::string::npos);
  EXPECT_EQ(r.rejected[1].line, 6);
  EXPECT_NE(r.rejected[1].message.find("columns"), std::string::npos);
}

TEST(DissertationCsv, CustomColumnOrder) {
  TempDir dir;
  // The MATLAB script's order: master x, y, area, remote x, y, area, UTC.
  const auto path = dir.Write("m.csv", "1,2,3,4,5,6,11:00:00\n");
  io::DissertationLayout layout;
  layout.master_x = 0;
  layout.master_y = 1;
  layout.master_area = 2;
  layout.remote_x = 3;
  layout.remote_y = 4;
  layout.remote_area = 5;
  const auto r = io::ReadDissertationCsv(path, layout);
  ASSERT_EQ(r.value.master.obs.size(), 1u);
  EXPECT_DOUBLE_EQ(r.value.master.obs[0].px.x(), 1);
  EXPECT_DOUBLE_EQ(r.value.remote.obs[0].px.x(), 4);
}

TEST(TruthCsv, GeodeticHeightsCarryUnitAndDatum) {
  TempDir dir;
  const auto ft = dir.Write("ft.csv",
                            "utc,lat_deg,lon_deg,h_msl_ft\n"
                            "11:29:13,35.40,-97.60,1300\n");
  EXPECT_THROW(io::ReadTruthCsv(ft, std::nullopt), InputError);  // MSL without geoid
  const auto r = io::ReadTruthCsv(ft, -27.0);
  ASSERT_EQ(r.value.samples.size(), 1u);
  EXPECT_NEAR(r.value.samples[0].lla.h_ellipsoid_m, 1300 * 0.3048 - 27.0, 1e-9);

  const auto noh = dir.Write("noh.csv", "utc,lat_deg,lon_deg,alt\n11:29:13,35.4,-97.6,1300\n");
  try {
    io::ReadTruthCsv(noh, std::nullopt);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("unit and datum"), std::string::npos) << e.what();
  }
}

TEST(TruthCsv, EcefRowsAndBadRows) {
  TempDir dir;
  const geo::Lla lla{35.4, -97.6, 365.0};
  const Eigen::Vector3d p = geo::EcefFromLla(lla);
  const auto path = dir.Write(
      "ecef.csv", "utc,x_ecef_m,y_ecef_m,z_ecef_m\n" + std::string("11:29:13,") +
                      std::to_string(p.x()) + "," + std::to_string(p.y()) + "," +
                      std::to_string(p.z()) + "\n" + "11:29:14,1,2,3\n" + "11:29:15,nan,2,3\n");
  const auto r = io::ReadTruthCsv(path, std::nullopt);
  ASSERT_EQ(r.value.samples.size(), 1u);
  EXPECT_NEAR(r.value.samples[0].lla.lat_deg, 35.4, 1e-7);
  EXPECT_NEAR(r.value.samples[0].lla.h_ellipsoid_m, 365.0, 1e-3);
  ASSERT_EQ(r.rejected.size(), 2u);
  EXPECT_EQ(r.rejected[0].line, 3);
  EXPECT_EQ(r.rejected[1].line, 4);
}

TEST(TruthCsv, InterpolationIsLinearAndRespectsGaps) {
  const geo::LocalFrame frame({35.4, -97.6, 360.0});
  io::TruthTrack truth;
  truth.base = TimeBase::kTimeOfDay;
  const Eigen::Vector3d a(0, -1000, 10), b(20, -1100, 20);
  truth.samples.push_back({0, frame.LlaFromEnu(a)});
  truth.samples.push_back({kNsPerSecond, frame.LlaFromEnu(b)});
  truth.samples.push_back({10 * kNsPerSecond, frame.LlaFromEnu(b)});
  const auto mid = io::InterpolateTruthEnu(truth, frame, kNsPerSecond / 4);
  ASSERT_TRUE(mid);
  EXPECT_LT((*mid - (a + 0.25 * (b - a))).norm(), 1e-4);
  EXPECT_FALSE(io::InterpolateTruthEnu(truth, frame, -1));
  EXPECT_FALSE(io::InterpolateTruthEnu(truth, frame, 5 * kNsPerSecond));  // 9 s gap
  EXPECT_TRUE(io::InterpolateTruthEnu(truth, frame, 5 * kNsPerSecond, 10 * kNsPerSecond));
}

TEST(TruthCsv, WriteReadRoundTrip) {
  TempDir dir;
  io::TruthTrack truth;
  truth.base = TimeBase::kUnixEpoch;
  truth.samples.push_back({1'400'000'000 * kNsPerSecond, {35.41, -97.61, 400.125}});
  truth.samples.push_back({1'400'000'000 * kNsPerSecond + 200'000'000, {35.42, -97.62, 410.5}});
  const auto path = (dir.path() / "truth.csv").string();
  io::WriteTruthCsv(path, truth);
  const auto r = io::ReadTruthCsv(path, std::nullopt);
  ASSERT_EQ(r.value.samples.size(), 2u);
  EXPECT_EQ(r.value.samples[1].t, truth.samples[1].t);
  EXPECT_NEAR(r.value.samples[1].lla.lat_deg, 35.42, 1e-10);
  EXPECT_NEAR(r.value.samples[1].lla.h_ellipsoid_m, 410.5, 1e-4);
}

// --- time stamps: representable range, leap seconds, checked seconds ---

std::string WhyNot(std::string_view text) {
  std::string why;
  EXPECT_FALSE(ParseUtc(text, &why)) << text;
  return why;
}

TEST(Time, YearsOutsideTheRangeAreRejectedNotWrapped) {
  // 2300 would overflow int64 ns and used to come out as 1716.
  const std::string why = WhyNot("2300-01-01T00:00:00Z");
  EXPECT_NE(why.find("year 2300"), std::string::npos) << why;
  EXPECT_NE(why.find("1970..2199"), std::string::npos) << why;
  EXPECT_FALSE(ParseUtc("1969-12-31T23:59:59Z"));
  EXPECT_FALSE(ParseUtc("9999-12-31T23:59:59Z"));
  // The ends of the range parse to the documented limits and round-trip.
  const auto lo = ParseUtc("1970-01-01T00:00:00Z");
  ASSERT_TRUE(lo);
  EXPECT_EQ(lo->t, kMinUnixNs);
  const auto hi = ParseUtc("2199-12-31T23:59:59.999999999Z");
  ASSERT_TRUE(hi);
  EXPECT_EQ(hi->t, kMaxUnixNs);
  EXPECT_EQ(FormatUtc(hi->t, TimeBase::kUnixEpoch), "2199-12-31T23:59:59.999999999Z");
}

TEST(Time, FormatNeverOverflowsAtTheInt64Limits) {
  EXPECT_EQ(FormatUtc(std::numeric_limits<TimeNs>::max(), TimeBase::kUnixEpoch),
            "2262-04-11T23:47:16.854775807Z");
  EXPECT_EQ(FormatUtc(std::numeric_limits<TimeNs>::min(), TimeBase::kUnixEpoch),
            "1677-09-21T00:12:43.145224192Z");
  EXPECT_EQ(FormatUtc(-1, TimeBase::kUnixEpoch), "1969-12-31T23:59:59.999999999Z");
  // Neither comes back as some other date: out of range is refused.
  EXPECT_FALSE(ParseUtc(FormatUtc(std::numeric_limits<TimeNs>::max(), TimeBase::kUnixEpoch)));
}

TEST(Time, LeapSecondOnlyOnIersDays) {
  EXPECT_TRUE(HasLeapSecond(2016, 12, 31));
  EXPECT_TRUE(HasLeapSecond(1972, 6, 30));
  EXPECT_TRUE(HasLeapSecond(2012, 6, 30));
  EXPECT_FALSE(HasLeapSecond(2013, 7, 26));
  EXPECT_FALSE(HasLeapSecond(2017, 12, 31));
  EXPECT_FALSE(HasLeapSecond(1971, 12, 31));
  // On a leap-second day 23:59:60 is the instant POSIX time calls the next
  // day's 00:00:00.
  const auto leap = ParseUtc("2016-12-31T23:59:60.5Z");
  ASSERT_TRUE(leap);
  EXPECT_EQ(leap->t, ParseUtc("2017-01-01T00:00:00.5Z")->t);
  const std::string why = WhyNot("2013-07-26T23:59:60Z");
  EXPECT_NE(why.find("without a leap second"), std::string::npos) << why;
  // A leap second is never anything but 23:59:60.
  EXPECT_NE(WhyNot("2016-12-31T12:00:60Z").find("23:59:60"), std::string::npos);
}

TEST(Time, BareTimeOfDayRefusesSecondSixty) {
  const std::string why = WhyNot("23:59:60");
  EXPECT_NE(why.find("without a date"), std::string::npos) << why;
  EXPECT_FALSE(ParseUtc("235960.5"));
  EXPECT_TRUE(ParseUtc("23:59:59.999999999"));
}

TEST(Time, CheckedSecondsRefuseWhatDoesNotFit) {
  EXPECT_EQ(FromSecondsChecked(0.25), 250'000'000);
  EXPECT_EQ(FromSecondsChecked(-1.5), -1'500'000'000);
  EXPECT_EQ(FromSecondsChecked(kMaxAbsSeconds), static_cast<TimeNs>(kMaxAbsSeconds * 1e9));
  EXPECT_FALSE(FromSecondsChecked(1e18));
  EXPECT_FALSE(FromSecondsChecked(-1e18));
  EXPECT_FALSE(FromSecondsChecked(std::numeric_limits<double>::infinity()));
  EXPECT_FALSE(FromSecondsChecked(std::numeric_limits<double>::quiet_NaN()));
  try {
    FromSecondsOrThrow(1e18, "--clock-offset");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("--clock-offset: 1e+18 s"), std::string::npos) << e.what();
  }
  // The unchecked form saturates instead of overflowing.
  EXPECT_EQ(FromSeconds(1e18), std::numeric_limits<TimeNs>::max());
  EXPECT_EQ(FromSeconds(-1e18), std::numeric_limits<TimeNs>::min());
  EXPECT_EQ(FromSeconds(std::numeric_limits<double>::quiet_NaN()), 0);
}

// --- text entry points, byte-order mark, cell ranges ---

constexpr char kBom[] = "\xEF\xBB\xBF";

// The first diagnostic's str(), or "" when there is none.
template <typename T>
std::string FirstRejected(const io::ReadResult<T>& r) {
  return r.rejected.empty() ? std::string() : r.rejected.front().str();
}

TEST(Track2dCsv, TextEntryPointSkipsAByteOrderMark) {
  const std::string body = "utc,frame,u_px,v_px,area_px\n11:29:13,1,100,200,30\n";
  const auto r = io::ParseTrack2dCsv(std::string(kBom) + body, "bom.csv", "master");
  EXPECT_TRUE(r.rejected.empty()) << FirstRejected(r);
  ASSERT_EQ(r.value.obs.size(), 1u);
  EXPECT_EQ(r.value.obs[0].px, Eigen::Vector2d(100, 200));
  EXPECT_EQ(r.value.camera, "master");
}

TEST(Track2dCsv, PathVersionSkipsAByteOrderMark) {
  TempDir dir;
  const auto path = dir.Write(
      "b.csv", std::string(kBom) + "utc,frame,u_px,v_px,area_px\n" + "11:29:13,1,100,200,30\n");
  EXPECT_EQ(io::ReadTrack2dCsv(path, "m").value.obs.size(), 1u);
}

TEST(Track2dCsv, OutOfRangeCellsAreRejectedNamingLineAndColumn) {
  const auto r = io::ParseTrack2dCsv(
      "utc,frame,u_px,v_px,area_px,bbox_x,bbox_y,bbox_w,bbox_h,state\n"
      "11:29:13.0,1,100,200,30,,,,,detected\n"
      "11:29:13.1,2,1e300,200,30,,,,,\n"           // line 3: u beyond 1e5 px
      "11:29:13.2,3,100,-100001,30,,,,,\n"         // line 4: v beyond -1e5
      "11:29:13.3,4,100,200,-1,,,,,\n"             // line 5: negative area
      "11:29:13.4,5,100,200,1e11,,,,,\n"           // line 6: area beyond 1e10
      "11:29:13.5,6,100,200,30,1,2,3,-4,\n"        // line 7: negative height
      "11:29:13.6,7,100,200,30,1,2,,,\n"           // line 8: half a box
      "11:29:13.7,-5,100,200,30,,,,,\n"            // line 9: negative frame
      "11:29:13.8,-1,100,200,30,0,0,100000,1,\n",  // line 10: ok, frame unknown
      "t.csv", "m");
  ASSERT_EQ(r.value.obs.size(), 2u);
  EXPECT_EQ(r.value.obs[1].frame, -1);
  EXPECT_EQ(r.value.obs[1].bbox.width, 100000);
  ASSERT_EQ(r.rejected.size(), 7u);
  const std::vector<std::pair<int, std::string>> expected = {
      {3, "column 3 (u_px)"},    {4, "column 4 (v_px)"},   {5, "column 5 (area_px)"},
      {6, "column 5 (area_px)"}, {7, "column 9 (bbox_h)"}, {8, "column 8 (bbox_w)"},
      {9, "column 2 (frame)"}};
  for (size_t k = 0; k < expected.size(); ++k) {
    EXPECT_EQ(r.rejected[k].file, "t.csv");
    EXPECT_EQ(r.rejected[k].line, expected[k].first) << r.rejected[k].str();
    EXPECT_NE(r.rejected[k].message.find(expected[k].second), std::string::npos)
        << r.rejected[k].str();
  }
  EXPECT_NE(r.rejected[0].message.find("outside the plausible range"), std::string::npos);
}

TEST(Track2dCsv, BadStampsSayWhy) {
  const auto r = io::ParseTrack2dCsv(
      "utc,frame,u_px,v_px,area_px\n"
      "2300-01-01T00:00:00Z,1,1,1,1\n"
      "2013-07-26T23:59:60Z,2,1,1,1\n"
      "2013-07-26T11:00:00Z,3,1,1,1\n",
      "t.csv", "m");
  ASSERT_EQ(r.value.obs.size(), 1u);
  ASSERT_EQ(r.rejected.size(), 2u);
  EXPECT_NE(r.rejected[0].str().find("t.csv:2: column 1 (utc)"), std::string::npos)
      << r.rejected[0].str();
  EXPECT_NE(r.rejected[0].message.find("year 2300"), std::string::npos);
  EXPECT_NE(r.rejected[1].message.find("without a leap second"), std::string::npos)
      << r.rejected[1].str();
}

TEST(DissertationCsv, TextEntryPointWithBomAndRangeChecks) {
  const auto r = io::ParseDissertationCsv(std::string(kBom) +
                                              "Remote X,Remote Y,Remote Area,Master X,Master "
                                              "Y,Master Area,UTC\n"
                                              "312,436,141,330,420,150,11:29:13.2\n"
                                              "1e300,436,141,330,420,150,11:29:13.3\n"
                                              "312,436,141,330,420,-2,11:29:13.4\n"
                                              "312,436,141,330,420,150,23:59:60\n",
                                          "d.csv");
  EXPECT_EQ(r.value.master.obs.size(), 1u);
  EXPECT_EQ(r.value.remote.obs.size(), 1u);
  ASSERT_EQ(r.rejected.size(), 3u);
  EXPECT_NE(r.rejected[0].str().find("d.csv:3: column 1 (remote x)"), std::string::npos)
      << r.rejected[0].str();
  EXPECT_NE(r.rejected[1].str().find("d.csv:4: column 6 (master area)"), std::string::npos)
      << r.rejected[1].str();
  EXPECT_NE(r.rejected[2].str().find("d.csv:5: column 7 (UTC)"), std::string::npos)
      << r.rejected[2].str();
}

TEST(DissertationCsv, NegativeLayoutColumnIsAnInputError) {
  io::DissertationLayout layout;
  layout.utc = -1;
  EXPECT_THROW(io::ParseDissertationCsv("1,2,3,4,5,6,11:00:00\n", "d.csv", layout), InputError);
}

TEST(TruthCsv, TextEntryPointWithBom) {
  const auto r = io::ParseTruthCsv(std::string(kBom) +
                                       "utc,lat_deg,lon_deg,h_ellipsoid_m\n"
                                       "2013-07-26T11:29:13Z,35.4,-97.6,365.3\n",
                                   "truth.csv", std::nullopt);
  EXPECT_TRUE(r.rejected.empty()) << FirstRejected(r);
  ASSERT_EQ(r.value.samples.size(), 1u);
  EXPECT_DOUBLE_EQ(r.value.samples[0].lla.h_ellipsoid_m, 365.3);
}

TEST(TruthCsv, LatLonHeightRangesAfterUnitConversion) {
  const auto r = io::ParseTruthCsv(
      "utc,lat_deg,lon_deg,h_msl_ft\n"
      "11:29:13,35.4,-97.6,1200\n"     // ok: 365.76 m MSL - 27 m
      "11:29:14,90.5,-97.6,1200\n"     // line 3: latitude
      "11:29:15,35.4,-180.5,1200\n"    // line 4: longitude (within 360 once accepted)
      "11:29:16,35.4,-97.6,400000\n"   // line 5: 121.9 km, above 100 km
      "11:29:17,35.4,-97.6,-4000\n"    // line 6: -1246 m, below -1000 m
      "11:29:18,35.4,-97.6,1e300\n"    // line 7: absurd
      "11:29:19,35.4,-97.6,328000\n",  // ok: 99.97 km - 27 m
      "truth.csv", -27.0);
  ASSERT_EQ(r.value.samples.size(), 2u);
  EXPECT_NEAR(r.value.samples[0].lla.h_ellipsoid_m, 1200 * 0.3048 - 27.0, 1e-9);
  ASSERT_EQ(r.rejected.size(), 5u);
  const std::vector<std::pair<int, std::string>> expected = {{3, "column 2 (lat_deg)"},
                                                             {4, "column 3 (lon_deg)"},
                                                             {5, "column 4 (h_msl_ft)"},
                                                             {6, "column 4 (h_msl_ft)"},
                                                             {7, "column 4 (h_msl_ft)"}};
  for (size_t k = 0; k < expected.size(); ++k) {
    EXPECT_EQ(r.rejected[k].line, expected[k].first) << r.rejected[k].str();
    EXPECT_NE(r.rejected[k].message.find(expected[k].second), std::string::npos)
        << r.rejected[k].str();
  }
  EXPECT_NE(r.rejected[2].message.find("ellipsoidal height"), std::string::npos);
}

TEST(TruthCsv, EcefOutsideTheShellOrHeightRangeIsRejected) {
  const auto r = io::ParseTruthCsv(
      "utc,x_ecef_m,y_ecef_m,z_ecef_m\n"
      "2013-07-26T11:29:13Z,-688831.8,-5159188.4,3674585.5\n"  // KOKC, 365 m: ok
      "2013-07-26T11:29:14Z,0,0,0\n"                           // the earth's centre
      "2013-07-26T11:29:15Z,6900000,0,0\n"                     // 522 km up
      "2013-07-26T11:29:16Z,1e300,0,0\n",
      "ecef.csv", std::nullopt);
  EXPECT_EQ(r.value.samples.size(), 1u);
  ASSERT_EQ(r.rejected.size(), 3u);
  EXPECT_NE(r.rejected[0].message.find("not near the surface"), std::string::npos);
  EXPECT_NE(r.rejected[1].message.find("ellipsoidal height"), std::string::npos)
      << r.rejected[1].str();
  EXPECT_NE(r.rejected[2].message.find("column 2 (x_ecef_m)"), std::string::npos)
      << r.rejected[2].str();
}

TEST(TruthCsv, AbsurdGeoidSeparationIsAnInputError) {
  EXPECT_THROW(io::ParseTruthCsv("utc,lat_deg,lon_deg,h_msl_m\n", "t.csv", 1e300), InputError);
  EXPECT_THROW(io::ParseTruthCsv("utc,lat_deg,lon_deg,h_msl_m\n", "t.csv",
                                 std::numeric_limits<double>::quiet_NaN()),
               InputError);
}

TEST(PointsCsv, TextEntryPointWithBomAndEnuRanges) {
  const auto r = analysis::ParsePointsCsv(
      std::string(kBom) +
          "utc,e_m,n_m,u_m,sigma_e_m,sigma_n_m,sigma_u_m,status\n"
          "2013-07-26T11:29:13.2Z,100,-20,5,1,2,0.5,ok\n"
          "2013-07-26T11:29:13.3Z,1e300,-20,5,1,2,0.5,ok\n"  // line 3: E beyond 1e6 m
          "2013-07-26T11:29:13.4Z,100,-20,5,1,-2,0.5,ok\n"   // line 4: negative sigma
          "2013-07-26T11:29:13.5Z,100,-20,5,1,,,smoothed\n"  // line 5: one sigma of three
          "2013-07-26T11:29:13.6Z,100,-20,5,,,,filtered\n"   // ok, no sigma
          "2013-07-26T11:29:13.7Z,,,,,,,monocular\n",        // counted, not a point
      "points.csv");
  ASSERT_EQ(r.value.points.size(), 2u);
  EXPECT_EQ(r.value.rows, 6);
  EXPECT_EQ(r.value.points[0].sigma_enu_m, Eigen::Vector3d(1, 2, 0.5));
  EXPECT_EQ(r.value.points[1].sigma_enu_m, Eigen::Vector3d::Constant(-1));
  ASSERT_EQ(r.rejected.size(), 3u);
  EXPECT_NE(r.rejected[0].str().find("points.csv:3: column 2 (e_m)"), std::string::npos)
      << r.rejected[0].str();
  EXPECT_NE(r.rejected[1].str().find("points.csv:4: column 6 (sigma_n_m)"), std::string::npos)
      << r.rejected[1].str();
  EXPECT_NE(r.rejected[2].str().find("points.csv:5: column 6 (sigma_n_m)"), std::string::npos)
      << r.rejected[2].str();
}

// --- The dissertation's Appendix C1 calibration-flight layout -------------

// One C1 row: remote x, y, area, master x, y, area, UTC, ECEF x, y, z of a
// point a little above KOKC's runway (`up` metres higher per row).
std::string C1Row(double master_x, const std::string& utc, double up) {
  const Eigen::Vector3d p = geo::EcefFromLla({35.40, -97.6057, 400.0 + up});
  return fmt::format("320,240,0,{},200.5,50,{},{:.3f},{:.3f},{:.3f}\n", master_x, utc, p.x(), p.y(),
                     p.z());
}

constexpr TimeNs kT13 = (11 * 3600 + 29 * 60 + 13) * kNsPerSecond;  // 11:29:13

TEST(CombinedCsv, AppendixC1RepeatedStampsAreSpreadAtTheRowRate) {
  // Five rows per second under a whole-second stamp; 11:29:14 has 4 rows
  // (logger jitter), 11:29:15 has 6 (one too many), 11:29:16 is missing,
  // 11:29:17 has 3 (begins a run after the gap), and one time cell is a
  // spreadsheet day fraction.
  std::string text;
  int n = 0;
  auto add = [&](const std::string& utc, int count) {
    for (int j = 0; j < count; ++j, ++n) text += C1Row(300 + n, utc, n);
  };
  add("11:29:13", 5);                     // lines 1-5
  add("11:29:14", 4);                     // lines 6-9
  add("11:29:15", 6);                     // lines 10-15
  add("11:29:17", 3);                     // lines 16-18
  text += C1Row(400, "0.478622685", 99);  // line 19
  io::CombinedOptions options;
  options.row_rate = 5;
  const auto r = io::ParseCombinedCsv(text, "c1.csv", options);
  const auto& master = r.value.tracks.master.obs;
  const auto& truth = r.value.truth.samples;
  EXPECT_EQ(r.value.data_rows, 19);
  ASSERT_EQ(master.size(), 17u);  // 18 good rows, one of 11:29:15's six does not fit
  ASSERT_EQ(truth.size(), 17u);
  EXPECT_EQ(r.value.tracks.master.base, TimeBase::kTimeOfDay);
  EXPECT_EQ(r.value.truth.base, TimeBase::kTimeOfDay);
  // Row j of a stamp -> stamp + j * 0.2 s, pixels and truth alike.
  for (int j = 0; j < 5; ++j) {
    EXPECT_EQ(master[j].t, kT13 + j * 200'000'000) << j;
    EXPECT_EQ(truth[j].t, master[j].t);
    EXPECT_DOUBLE_EQ(master[j].px.x(), 300 + j);
  }
  EXPECT_EQ(master[5].t, kT13 + kNsPerSecond);                     // 11:29:14, start-aligned
  EXPECT_EQ(master[8].t, kT13 + kNsPerSecond + 600'000'000);       // its 4th row
  EXPECT_EQ(master[13].t, kT13 + 2 * kNsPerSecond + 800'000'000);  // 11:29:15's 5th row
  // 11:29:17 begins a run with 3 rows: aligned to the end of its second.
  EXPECT_EQ(master[14].t, kT13 + 4 * kNsPerSecond + 400'000'000);
  EXPECT_EQ(master[16].t, kT13 + 4 * kNsPerSecond + 800'000'000);
  EXPECT_DOUBLE_EQ(master[16].px.x(), 317);
  // The truth of a row is that row's position.
  EXPECT_NEAR(truth[16].lla.h_ellipsoid_m, 417.0, 1e-3);
  EXPECT_NEAR(truth[16].lla.lat_deg, 35.40, 1e-8);
  // The remote's (320, 240, 0) is "no detection".
  ASSERT_EQ(r.value.tracks.remote.obs.size(), 17u);
  EXPECT_EQ(r.value.tracks.remote.obs[0].state, io::DetectionState::kNone);
  EXPECT_EQ(master[0].state, io::DetectionState::kDetected);

  ASSERT_EQ(r.rejected.size(), 2u);
  std::vector<std::string> msgs;
  for (const auto& d : r.rejected) msgs.push_back(d.str());
  EXPECT_NE(msgs[0].find("c1.csv:19: column 7 (utc)"), std::string::npos) << msgs[0];
  EXPECT_NE(msgs[0].find("day fraction (≈11:29:1"), std::string::npos) << msgs[0];
  EXPECT_NE(msgs[1].find("c1.csv:15: row 6 of 6 stamped 11:29:15"), std::string::npos) << msgs[1];
  EXPECT_NE(msgs[1].find("holds 5 rows"), std::string::npos) << msgs[1];
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_NE(r.warnings[0].find("c1.csv: spread 17 repeated stamps at 5 rows/s over 4 seconds"),
            std::string::npos)
      << r.warnings[0];
  EXPECT_NE(r.warnings[0].find("1 seconds with fewer rows that begin a run"), std::string::npos)
      << r.warnings[0];
  EXPECT_NE(r.warnings[0].find("1 other seconds had fewer than 5 rows"), std::string::npos)
      << r.warnings[0];
  EXPECT_NE(r.warnings[0].find("1 rows did not fit"), std::string::npos) << r.warnings[0];
}

TEST(CombinedCsv, WithoutRowRateRepeatsAreDuplicatesAndTheMessageSuggestsIt) {
  std::string text;
  for (int j = 0; j < 5; ++j) text += C1Row(300 + j, "11:29:13", j);
  for (int j = 0; j < 5; ++j) text += C1Row(310 + j, "11:29:14", j);
  const auto r = io::ParseCombinedCsv(text, "c1.csv", {});
  ASSERT_EQ(r.value.tracks.master.obs.size(), 2u);  // today's behaviour: first row per stamp
  EXPECT_DOUBLE_EQ(r.value.tracks.master.obs[1].px.x(), 310);
  ASSERT_EQ(r.rejected.size(), 8u);
  EXPECT_EQ(r.rejected[0].line, 2);
  EXPECT_NE(r.rejected[0].message.find("duplicate time stamp (same as line 1)"), std::string::npos);
  EXPECT_NE(r.rejected[0].message.find("--row-rate"), std::string::npos) << r.rejected[0].message;
  EXPECT_TRUE(r.warnings.empty());
}

TEST(CombinedCsv, HeaderNamesSelectTheColumnsWithLlaTruth) {
  // Any order, dissertation-like names ("Master X"), an extra column that
  // is ignored, and MSL feet that need the geoid separation.
  const std::string text =
      "UTC,Master X,Master Y,Master Area,note,lat_deg,lon_deg,h_msl_ft,Remote X,Remote Y,"
      "Remote Area\n"
      "113000,330.5,200,40,a,35.4,-97.6,1500,320,240,0\n"
      "113000,331.5,201,41,b,35.4,-97.6,1510,100,120,30\n";
  io::CombinedOptions options;
  options.row_rate = 5;
  EXPECT_THROW(io::ParseCombinedCsv(text, "c1.csv", options), InputError);  // no geoid
  options.geoid_separation_m = -28.0;
  const auto r = io::ParseCombinedCsv(text, "c1.csv", options);
  ASSERT_TRUE(r.rejected.empty()) << r.rejected[0].str();
  ASSERT_EQ(r.value.tracks.master.obs.size(), 2u);
  EXPECT_DOUBLE_EQ(r.value.tracks.master.obs[1].px.x(), 331.5);
  EXPECT_DOUBLE_EQ(r.value.tracks.remote.obs[1].px.y(), 120);
  // The first stamp has 2 of 5 rows: aligned to the end of 11:30:00.
  EXPECT_EQ(r.value.truth.samples[0].t, (11 * 3600 + 30 * 60) * kNsPerSecond + 600'000'000);
  EXPECT_NEAR(r.value.truth.samples[1].lla.h_ellipsoid_m, 1510 * 0.3048 - 28.0, 1e-6);
}

TEST(CombinedCsv, HeaderlessFileWithAColumnOrder) {
  const Eigen::Vector3d p = geo::EcefFromLla({35.40, -97.6057, 400.0});
  const std::string row =
      fmt::format("{:.3f},{:.3f},{:.3f},11:29:13,331,201,41\n", p.x(), p.y(), p.z());
  io::CombinedOptions options;
  options.columns =
      io::SplitColumnNames("x_ecef_m,y_ecef_m,z_ecef_m,utc,master_x,master_y,master_area");
  const auto r = io::ParseCombinedCsv(row, "h.csv", options);
  ASSERT_EQ(r.value.tracks.master.obs.size(), 1u);
  EXPECT_TRUE(r.value.tracks.remote.obs.empty());  // no remote columns
  EXPECT_DOUBLE_EQ(r.value.tracks.master.obs[0].px.x(), 331);
  EXPECT_NEAR(r.value.truth.samples[0].lla.h_ellipsoid_m, 400.0, 1e-3);
  // The default order (Appendix C's seven, then ECEF) does not fit this row.
  const auto d = io::ParseCombinedCsv(row, "h.csv", {});
  EXPECT_TRUE(d.value.truth.samples.empty());
  ASSERT_EQ(d.rejected.size(), 1u);
  EXPECT_EQ(d.rejected[0].line, 1);

  std::string error;
  EXPECT_FALSE(io::CombinedLayoutFromNames(io::SplitColumnNames("utc,master_x,master_y,bogus"),
                                           false, &error));
  EXPECT_NE(error.find("column 4: unknown name 'bogus'"), std::string::npos) << error;
  EXPECT_FALSE(io::CombinedLayoutFromNames(
      io::SplitColumnNames("utc,master_x,master_y,master_area"), false, &error));
  EXPECT_NE(error.find("truth columns"), std::string::npos) << error;
  EXPECT_FALSE(io::CombinedLayoutFromNames(
      io::SplitColumnNames("utc,utc,master_x,master_y,master_area,x_ecef_m,y_ecef_m,z_ecef_m"),
      false, &error));
  EXPECT_NE(error.find("columns 1 and 2 are both 'utc'"), std::string::npos) << error;
  options.columns = io::SplitColumnNames("utc,master_x");
  EXPECT_THROW(io::ParseCombinedCsv(row, "h.csv", options), InputError);
  EXPECT_THROW(io::ParseCombinedCsv("", "e.csv", {}), InputError);
}

TEST(DissertationCsv, RowRateSpreadsAppendixCRepeatedStamps) {
  std::string text = "Remote X,Remote Y,Remote Area,Master X,Master Y,Master Area,UTC\n";
  for (int j = 0; j < 5; ++j) text += fmt::format("1,2,3,{},5,6,11:29:13\n", 300 + j);
  for (int j = 0; j < 5; ++j) text += fmt::format("1,2,3,{},5,6,11:29:14\n", 310 + j);
  io::DissertationLayout layout;
  const auto dropped = io::ParseDissertationCsv(text, "d.csv", layout);
  EXPECT_EQ(dropped.value.master.obs.size(), 2u);
  EXPECT_EQ(dropped.rejected.size(), 8u);  // reported once, not per camera
  layout.row_rate = 5;
  const auto r = io::ParseDissertationCsv(text, "d.csv", layout);
  EXPECT_TRUE(r.rejected.empty());
  ASSERT_EQ(r.value.master.obs.size(), 10u);
  ASSERT_EQ(r.value.remote.obs.size(), 10u);
  for (int j = 0; j < 10; ++j) {
    EXPECT_EQ(r.value.master.obs[j].t, kT13 + j * 200'000'000);
    EXPECT_EQ(r.value.remote.obs[j].t, r.value.master.obs[j].t);
    EXPECT_DOUBLE_EQ(r.value.master.obs[j].px.x(), j < 5 ? 300 + j : 305 + j);
  }
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_NE(r.warnings[0].find("spread 10 repeated stamps at 5 rows/s over 2 seconds"),
            std::string::npos)
      << r.warnings[0];
}

TEST(StampSpread, FractionalStampsAreBoundedByTheNextStamp) {
  // 10 Hz stamps where one stamp repeats 3 times: at 20 rows/s the third row
  // would reach the next stamp.
  std::vector<TimeNs> t = {0, 100'000'000, 100'000'000, 100'000'000, 200'000'000};
  const std::vector<int> lines = {2, 3, 4, 5, 6};
  std::vector<Diagnostic> rejected;
  io::StampSpread spread;
  const auto keep = io::SpreadRepeatedStamps(t, lines, 20, "f.csv", rejected, &spread);
  ASSERT_EQ(keep.size(), 4u);
  EXPECT_EQ(t[keep[1]], 100'000'000);
  EXPECT_EQ(t[keep[2]], 150'000'000);
  EXPECT_EQ(t[keep[3]], 200'000'000);
  ASSERT_EQ(rejected.size(), 1u);
  EXPECT_EQ(rejected[0].line, 5);
  EXPECT_NE(rejected[0].message.find("the next stamp (line 6)"), std::string::npos)
      << rejected[0].message;
  EXPECT_EQ(spread.rows_dropped, 1);
  // Unique stamps: nothing to do, and the warning says so.
  std::vector<TimeNs> u = {kT13, kT13 + 200'000'000};
  const auto all = io::SpreadRepeatedStamps(u, {1, 2}, 5, "u.csv", rejected, &spread);
  EXPECT_EQ(all.size(), 2u);
  EXPECT_EQ(u[1], kT13 + 200'000'000);
  EXPECT_NE(spread.Describe().find("nothing spread"), std::string::npos) << spread.Describe();
}

}  // namespace
}  // namespace deptrack
