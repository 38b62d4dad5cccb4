// The command line's range checks, through the real executable: every
// numeric option refuses NaN, infinity and values outside its documented
// range (README "Valid ranges") with a usage error (exit 2) naming the
// option, the value and, for lists, the element, before anything runs.

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "deptrack/io/tracks.hpp"
#include "support/support.hpp"

namespace deptrack {
namespace {

using CommandRun = testing::ShellRun;

// deptrack with these arguments; stdout and stderr together.
CommandRun RunDeptrack(const std::string& args) {
  return testing::Shell(std::string(DEPTRACK_BINARY) + " " + args + " 2>&1");
}

std::string Site() { return testing::RepoPath("config/kokc_17r.toml"); }

// Expects a usage error (exit 2) whose message names every one of `parts`.
void ExpectRefused(const std::string& args, std::initializer_list<std::string> parts) {
  SCOPED_TRACE(args);
  const CommandRun r = RunDeptrack(args);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  for (const auto& p : parts)
    EXPECT_NE(r.output.find(p), std::string::npos) << p << " not in:\n" << r.output;
}

TEST(CliRanges, SimulateRefusesAHugeFrameRateWithoutRunning) {
  // This used to run on for ever with no output.
  const testing::TempDir dir;
  const std::string out = (dir.path() / "sim").string();
  ExpectRefused("simulate --site " + Site() + " --out " + out + " --frame-rate 1e6",
                {"--frame-rate", "1e6", "[0.1, 1000] Hz"});
  EXPECT_FALSE(std::filesystem::exists(out)) << "simulate started writing";
  ExpectRefused("simulate --out " + out + " --frame-rate nan", {"--frame-rate", "nan", "finite"});
  ExpectRefused("simulate --out " + out + " --frame-rate 0", {"--frame-rate"});
  ExpectRefused("simulate --out " + out + " --video --video-seconds inf", {"--video-seconds"});
  ExpectRefused("simulate --out " + out + " --video --video-seconds 1e9", {"--video-seconds"});
  EXPECT_FALSE(std::filesystem::exists(out));
}

TEST(CliRanges, NegativeSeedIsRefusedNotWrapped) {
  const testing::TempDir dir;
  const std::string out = "--out " + (dir.path() / "sim").string();
  ExpectRefused("simulate " + out + " --seed -1", {"--seed", "-1", "[0, 4294967295]"});
  ExpectRefused("simulate " + out + " --seed 1e3", {"--seed", "not an integer"});
  ExpectRefused("simulate " + out + " --seed 18446744073709551616", {"--seed"});
}

TEST(CliRanges, ClockOffsetsBeyondADayAreRefused) {
  const testing::TempDir dir;
  ExpectRefused("simulate --out " + (dir.path() / "sim").string() + " --clock-offset 1e18",
                {"--clock-offset", "1e18", "86400"});
  ExpectRefused("calibrate --site " + Site() + " --camera master --clock-offset 1e18",
                {"--clock-offset", "1e18"});
  ExpectRefused("calibrate --site " + Site() + " --camera master --clock-search 1e6",
                {"--clock-search"});
}

TEST(CliRanges, GeoRefusesNonFiniteCoordinatesNamingTheElement) {
  // `geo --enu inf,0,0` printed NaN.
  const CommandRun r =
      RunDeptrack("geo --site " + Site() + " --enu inf,0,0 --unit m --datum ellipsoid");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--enu"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("element 1 (east)"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("'inf'"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("nan"), std::string::npos) << r.output;
  ExpectRefused("geo --site " + Site() + " --enu 0,0,nan --unit m --datum ellipsoid",
                {"--enu", "element 3 (up)", "nan"});
  ExpectRefused("geo --site " + Site() + " --lla 95,-97.6,1200 --unit ft --datum msl",
                {"--lla", "element 1 (latitude)", "95"});
  ExpectRefused("geo --site " + Site() + " --lla 35.4,-97.6,1e300 --unit ft --datum msl",
                {"--lla", "element 3 (height)", "1e300"});
  // A valid point still converts.
  EXPECT_EQ(
      RunDeptrack("geo --site " + Site() + " --enu 0,0,0 --unit m --datum ellipsoid").exit_code, 0);
}

TEST(CliRanges, PlanChecksEveryListElementAndTheOverrides) {
  ExpectRefused("plan --site " + Site() + " --heights nan", {"--heights", "element 1", "nan"});
  ExpectRefused("plan --site " + Site() + " --heights 0,50,1e300",
                {"--heights", "element 3", "1e300", "[-100, 10000] m"});
  ExpectRefused("plan --site " + Site() + " --cross 0,-inf", {"--cross", "element 2", "-inf"});
  ExpectRefused("plan --site " + Site() + " --focal-mm 0", {"--focal-mm", "[1, 2000] mm"});
  ExpectRefused("plan --site " + Site() + " --toe-in-deg 90", {"--toe-in-deg", "(0, 90)"});
  ExpectRefused("plan --site " + Site() + " --range-step 0.001", {"--range-step"});
  std::string many = "0";
  for (int i = 1; i <= 64; ++i) many += "," + std::to_string(i);
  ExpectRefused("plan --site " + Site() + " --heights " + many, {"--heights", "65"});
}

TEST(CliRanges, OtherCommandsCheckTheirNumbers) {
  const std::string site = Site();
  ExpectRefused("replay --calib a.toml --video master=a.avi --queue-capacity 0",
                {"--queue-capacity", "[1, 4096]"});
  ExpectRefused("replay --calib a.toml --video master=a.avi --queue-capacity -1",
                {"--queue-capacity", "-1"});
  ExpectRefused("replay --calib a.toml --video master=a.avi --pixel-sigma nan", {"--pixel-sigma"});
  ExpectRefused("triangulate --calib a.toml --out p.csv --max-gap inf", {"--max-gap", "inf"});
  ExpectRefused("triangulate --calib a.toml --out p.csv --pixel-sigma 0", {"--pixel-sigma"});
  ExpectRefused(
      "evaluate --points " + site + " --truth " + site + " --site " + site + " --max-range nan",
      {"--max-range", "nan"});
  ExpectRefused(
      "evaluate --points " + site + " --truth " + site + " --site " + site + " --match-px -5",
      {"--match-px"});
  ExpectRefused("calibrate --site " + site + " --camera master --geoid-separation 1e3",
                {"--geoid-separation"});
  ExpectRefused("calibrate --site " + site + " --camera master --position-sigma inf",
                {"--position-sigma"});
}

TEST(CliCombined, RowRateAndColumnsAreChecked) {
  const std::string site = Site();
  ExpectRefused("calibrate --site " + site + " --camera master --row-rate 1e9",
                {"--row-rate", "1e9", "rows/s"});
  ExpectRefused("calibrate --site " + site + " --camera master --row-rate nan", {"--row-rate"});
  ExpectRefused("calibrate --site " + site + " --camera master --columns utc,bogus",
                {"--columns", "unknown name 'bogus'"});
  ExpectRefused("triangulate --calib a.toml --out p.csv --row-rate -1", {"--row-rate", "-1"});
  ExpectRefused("triangulate --calib a.toml --out p.csv --columns utc,utc", {"--columns"});
}

// Pixel of `track` at time t, linearly interpolated between detections at
// most 0.1 s apart; nullopt when there is none.
std::optional<Eigen::Vector3d> PixelAt(const io::Track2d& track, TimeNs t) {
  const auto& o = track.obs;
  for (size_t i = 1; i < o.size(); ++i) {
    if (o[i - 1].t <= t && t <= o[i].t && o[i].t - o[i - 1].t <= kNsPerSecond / 10 &&
        o[i - 1].state == io::DetectionState::kDetected &&
        o[i].state == io::DetectionState::kDetected) {
      const double w =
          static_cast<double>(t - o[i - 1].t) / static_cast<double>(o[i].t - o[i - 1].t);
      const Eigen::Vector3d a(o[i - 1].px.x(), o[i - 1].px.y(), o[i - 1].area_px);
      const Eigen::Vector3d b(o[i].px.x(), o[i].px.y(), o[i].area_px);
      return a + w * (b - a);
    }
  }
  return std::nullopt;
}

TEST(CliCombined, CalibrateUsesEveryRowOfAnAppendixC1File) {
  // A simulated calibration flight rewritten in Appendix C1's layout: one row
  // per 5 Hz GPS sample with whole-second stamps (five rows share a stamp).
  const testing::TempDir dir;
  const std::string sim = (dir.path() / "sim").string();
  ASSERT_EQ(RunDeptrack("simulate --site " + Site() + " --out " + sim).exit_code, 0);
  const auto truth = io::ReadTruthCsv(sim + "/calib1_truth.csv", std::nullopt).value;
  const auto master = io::ReadTrack2dCsv(sim + "/calib1_master.csv", "master").value;
  const auto remote = io::ReadTrack2dCsv(sim + "/calib1_remote.csv", "remote").value;
  const std::string c1 = (dir.path() / "c1.csv").string();
  int rows = 0;
  {
    std::ofstream out(c1);
    for (const auto& s : truth.samples) {
      const auto m = PixelAt(master, s.t), r = PixelAt(remote, s.t);
      if (!m) continue;  // a master calibration: rows the master sees
      const Eigen::Vector3d rr = r.value_or(Eigen::Vector3d(320, 240, 0));
      const Eigen::Vector3d p = geo::EcefFromLla(s.lla);
      const std::string stamp = FormatUtc(s.t / kNsPerSecond * kNsPerSecond, TimeBase::kUnixEpoch);
      out << fmt::format("{:.3f},{:.3f},{:.1f},{:.3f},{:.3f},{:.1f},{},{:.3f},{:.3f},{:.3f}\n",
                         rr.x(), rr.y(), rr.z(), m->x(), m->y(), m->z(), stamp.substr(11, 8), p.x(),
                         p.y(), p.z());
      ++rows;
    }
  }
  ASSERT_GT(rows, 100);
  const std::string base = "calibrate --site " + Site() + " --camera master --combined " + c1 +
                           " --estimate-clock-offset";
  const CommandRun spread = RunDeptrack(base + " --row-rate 5");
  ASSERT_EQ(spread.exit_code, 0) << spread.output;
  EXPECT_NE(spread.output.find(fmt::format("{}: {} data rows, {} used (0 rejected), {} master "
                                           "detections",
                                           c1, rows, rows, rows)),
            std::string::npos)
      << spread.output;
  EXPECT_NE(spread.output.find("repeated stamps at 5 rows/s over"), std::string::npos)
      << spread.output;
  // Without the row rate only one row per second is used, and each
  // dropped row says what to do.
  const CommandRun dropped = RunDeptrack(base);
  EXPECT_NE(dropped.output.find("give --row-rate"), std::string::npos) << dropped.output;
  EXPECT_EQ(dropped.output.find(fmt::format("{} used", rows)), std::string::npos) << dropped.output;
  // The camera must be one of the file's.
  const CommandRun wrong = RunDeptrack("calibrate --site " + Site() + " --camera side --combined " +
                                       c1 + " --row-rate 5");
  EXPECT_EQ(wrong.exit_code, 65) << wrong.output;
  EXPECT_NE(wrong.output.find("not \"side\""), std::string::npos) << wrong.output;
}

}  // namespace
}  // namespace deptrack
