// Replays every fuzz target's seed corpus (fuzz/corpus/<target>/) and every
// input a fuzzer once crashed on (fuzz/crashes/<target>/) through the same
// target code libFuzzer runs (fuzz/*.cpp, compiled here without libFuzzer).
// An input passes when the parser returns or throws InputError; any other
// exception (including a broken invariant of the result) fails the test,
// and a crash or sanitizer report (in the ASan build) fails the run.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <string>
#include <vector>

#include "fuzz_target.hpp"

namespace deptrack {
namespace {

namespace fs = std::filesystem;

// Every target in fuzz/ (tools/fuzz.sh runs the same list).
const std::vector<std::string> kTargets = {"calibration_toml", "dissertation_csv", "points_csv",
                                           "site_toml",        "stamps_csv",       "track2d_csv",
                                           "tracker_toml",     "truth_csv",        "utc"};

const fuzz::Target* FindTarget(const std::string& name) {
  for (const auto& t : fuzz::Registry())
    if (name == t.name) return &t;
  return nullptr;
}

std::vector<fs::path> InputsOf(const std::string& target) {
  std::vector<fs::path> files;
  for (const char* kind : {"corpus", "crashes"}) {
    const fs::path dir = fs::path(DEPTRACK_FUZZ_DIR) / kind / target;
    if (!fs::is_directory(dir)) continue;
    for (const auto& e : fs::directory_iterator(dir))
      if (e.is_regular_file()) files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

TEST(FuzzRegression, EveryTargetIsLinkedAndHasASeedCorpus) {
  std::set<std::string> registered;
  for (const auto& t : fuzz::Registry()) registered.insert(t.name);
  EXPECT_EQ(registered, std::set<std::string>(kTargets.begin(), kTargets.end()));
  for (const auto& name : kTargets) {
    EXPECT_TRUE(fs::is_directory(fs::path(DEPTRACK_FUZZ_DIR) / "corpus" / name)) << name;
  }
}

class FuzzReplay : public ::testing::TestWithParam<std::string> {};

TEST_P(FuzzReplay, EveryCorpusAndCrashInputIsHandled) {
  const fuzz::Target* target = FindTarget(GetParam());
  ASSERT_NE(target, nullptr) << GetParam() << " is not linked into this test";
  const auto inputs = InputsOf(GetParam());
  ASSERT_FALSE(inputs.empty()) << "no seed inputs for " << GetParam();
  for (const auto& path : inputs) {
    const std::string data = Slurp(path);
    try {
      target->run(reinterpret_cast<const std::uint8_t*>(data.data()), data.size());
    } catch (const std::exception& e) {
      ADD_FAILURE() << path << ": " << e.what();
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Targets, FuzzReplay, ::testing::ValuesIn(kTargets),
                         [](const ::testing::TestParamInfo<std::string>& param_info) {
                           return param_info.param;
                         });

// The harness itself: InputError is swallowed, anything else reaches the
// caller (so libFuzzer sees it as a crash and this test as a failure).
TEST(FuzzRegression, HarnessSwallowsInputErrorOnly) {
  const std::uint8_t byte = 'x';
  EXPECT_EQ(fuzz::RunBody([](const std::string&) { throw InputError("bad"); }, &byte, 1), 0);
  EXPECT_EQ(fuzz::RunBody([](const std::string&) { throw ConfigError("bad"); }, &byte, 1), 0);
  EXPECT_THROW(fuzz::RunBody([](const std::string&) { throw std::out_of_range("bug"); }, &byte, 1),
               std::out_of_range);
  std::string seen;
  static std::string* sink = nullptr;
  sink = &seen;
  fuzz::RunBody([](const std::string& text) { *sink = text; }, &byte, 1);
  EXPECT_EQ(seen, "x");
}

}  // namespace
}  // namespace deptrack
