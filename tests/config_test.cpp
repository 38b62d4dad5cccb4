// Every shipped config/*.toml must load and validate. Site files are those
// with a top-level [site] table; other kinds are skipped here (their own
// tests load them), but at least one site file must exist. Also the valid
// ranges of the tracker options file, named at the key's line and column.

#include <gtest/gtest.h>
#include <toml++/toml.h>

#include <cctype>
#include <cmath>
#include <filesystem>
#include <string>

#include "deptrack/core/error.hpp"
#include "deptrack/site/site.hpp"
#include "deptrack/track/tracker.hpp"
#include "support/support.hpp"

namespace deptrack {
namespace {

TEST(Config, EveryShippedSiteFileLoadsAndValidates) {
  int sites = 0;
  for (const auto& entry : std::filesystem::directory_iterator(testing::RepoPath("config"))) {
    if (entry.path().extension() != ".toml") continue;
    const std::string path = entry.path().string();
    SCOPED_TRACE(path);
    toml::table root;
    ASSERT_NO_THROW(root = toml::parse_file(path)) << "not valid TOML";
    if (!root.contains("site")) continue;
    ++sites;
    site::Site s;
    ASSERT_NO_THROW(s = site::LoadSite(path));
    EXPECT_EQ(s.Validate(), "");
    EXPECT_FALSE(s.cameras.empty());
    site::InstallationGeometry g;
    ASSERT_NO_THROW(g = site::ComputeInstallationGeometry(s));
    EXPECT_EQ(g.cameras.size(), s.cameras.size());
    // The effective values read back as the same site.
    EXPECT_NO_THROW(site::SiteFromToml(site::Describe(s), path + " (described)"));
  }
  EXPECT_GE(sites, 1) << "no config/*.toml with a [site] table";
}

// --- Tracker options: valid ranges (README "Valid ranges") --------------------

// The message of the ConfigError that `text` as a [tracker] table of
// "cams.toml" gives, or "no error".
std::string TrackerErrorOf(const std::string& text) {
  try {
    track::TrackerOptionsFromToml(toml::parse(text), "cams.toml");
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "no error";
}

TEST(TrackerConfigRanges, OutOfRangeValuesAreNamedAtTheirLineAndColumn) {
  struct Case {
    std::string text;
    int line;
    std::string key;
  };
  const Case cases[] = {
      {"frame_gap = 4\nmax_coast_frames = 1000000000\n", 2, "max_coast_frames"},
      {"window_margin_px = 1e300\n", 1, "window_margin_px"},
      {"max_area_px = 1e12\n", 1, "max_area_px"},
      {"confirm_window = 100\n", 1, "confirm_window"},
      {"gate_chi2 = 0\n", 1, "gate_chi2"},
      {"measurement_noise_px = 1e9\n", 1, "measurement_noise_px"},
      {"start_rect_width_px = 100000\n", 1, "start_rect_width_px"},
      {"max_tentatives = 0\n", 1, "max_tentatives"},
      {"end_frames = -3\n", 1, "end_frames"},
      {"illumination_jump_gray = 300.0\n", 1, "illumination_jump_gray"},
      // Relations name the key that breaks them, at its line.
      {"frame_gap = 12\nframe_gap_max = 8\n", 2, "frame_gap_max"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.text);
    const std::string msg = TrackerErrorOf(c.text);
    const std::string where = "cams.toml:" + std::to_string(c.line) + ":";
    EXPECT_EQ(msg.rfind(where, 0), 0u) << msg;
    EXPECT_TRUE(msg.size() > where.size() &&
                std::isdigit(static_cast<unsigned char>(msg[where.size()])))
        << "no column: " << msg;
    EXPECT_NE(msg.find(c.key), std::string::npos) << msg;
  }
}

TEST(TrackerConfigRanges, NanAndInfinityAreRefused) {
  for (const std::string text :
       {"window_sigma = nan\n", "accel_noise_px_s2 = inf\n", "max_speed_px_per_frame = -inf\n"}) {
    SCOPED_TRACE(text);
    const std::string msg = TrackerErrorOf(text);
    EXPECT_EQ(msg.rfind("cams.toml:1:", 0), 0u) << msg;
    EXPECT_NE(msg.find("finite"), std::string::npos) << msg;
  }
  // In memory: NaN fails every range, with the field named.
  track::TrackerOptions o;
  o.window_sigma = std::nan("");
  EXPECT_NE(o.Validate().find("window_sigma"), std::string::npos) << o.Validate();
  o = {};
  o.silhouette_min_area_px = INFINITY;
  EXPECT_NE(o.Validate().find("silhouette_min_area_px"), std::string::npos) << o.Validate();
}

}  // namespace
}  // namespace deptrack
