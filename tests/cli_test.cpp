// The command line's range checks, through the real executable: every
// numeric option refuses NaN, infinity and values outside its documented
// range (README "Valid ranges") with a usage error (exit 2) naming the
// option, the value and, for lists, the element, before anything runs.

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <string>

#include "support/support.hpp"

namespace deptrack {
namespace {

struct CommandRun {
  int exit_code = -1;  // -1 when the process did not exit normally
  std::string output;  // stdout and stderr
};

CommandRun RunDeptrack(const std::string& args) {
  const std::string cmd = std::string(DEPTRACK_BINARY) + " " + args + " 2>&1";
  CommandRun r;
  FILE* p = popen(cmd.c_str(), "r");
  if (p == nullptr) return r;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.output.append(buf.data(), n);
  const int status = pclose(p);
  if (WIFEXITED(status)) r.exit_code = WEXITSTATUS(status);
  return r;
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

}  // namespace
}  // namespace deptrack
