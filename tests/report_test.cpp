// `deptrack report`: reading analysed-departure folders (errors name the
// file and key or line), the plots as real PNG and SVG files, the summary's
// rows and columns, and the HTML page opened in headless Chromium (every
// image loads; the screenshot is not blank). The fixtures are written here:
// straight climbs at a known gradient, one of them failing.

#include "deptrack/report/report.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "deptrack/core/error.hpp"
#include "support/support.hpp"

namespace deptrack {
namespace {

namespace fs = std::filesystem;
using report::Departure;

constexpr double kFt = 0.3048;
constexpr double kNm = 1852.0;
// ft/NM to m/m.
double Gradient(double ft_per_nm) { return ft_per_nm * kFt / kNm; }

struct FixtureSpec {
  std::string id;
  std::string first_utc;
  double climb_ft_per_nm = 250;
  bool truth = false;
  bool turn_figure = false;  // an extra figure key, only in this departure
  std::string aircraft = "B738";
};

nlohmann::ordered_json Nullable(double v) {
  return std::isnan(v) ? nlohmann::ordered_json() : nlohmann::ordered_json(v);
}

// A departure to the south from a 3 km runway (start at N = 3000 m, DER at
// the origin): the ground roll, lift-off 300 m before the DER, then a
// straight climb at spec.climb_ft_per_nm out to 4 NM with a slow weave
// across the centreline. TERPS criteria: 200 ft/NM minimum, 40:1 surface.
void WriteFixture(const fs::path& dir, const FixtureSpec& spec) {
  fs::create_directories(dir);
  const double g = Gradient(spec.climb_ft_per_nm);
  const double min_g = Gradient(200);
  const auto height = [&](double along) { return std::max(0.0, (along + 300) * g); };
  const auto sigma_h = [](double along) { return 2.0 + 0.003 * std::max(0.0, along); };

  std::string header =
      "utc,e_m,n_m,along_m,cross_m,height_m,track_distance_m,sigma_along_m,sigma_cross_m,"
      "sigma_height_m,ground_speed_mps,sigma_ground_speed_mps,climb_rate_mps,"
      "sigma_climb_rate_mps,track_deg,sigma_track_deg,lat_deg,lon_deg,h_ellipsoid_m,segment\n";
  std::string csv = header, truth_csv = header;
  for (int i = 0; i <= 200; ++i) {
    const double along = -2500 + i * (2500 + 4 * kNm) / 200;
    const double cross = along > 0 ? 25 * std::sin(along / 1500) : 0;
    const double h = height(along);
    const double t = 10.0 + i * 0.4;
    const std::string utc =
        spec.first_utc.substr(0, 11) +
        fmt::format("11:{:02d}:{:06.3f}Z", static_cast<int>(t) / 60, std::fmod(t, 60.0));
    const char* seg = along < -300 ? "roll" : "climb";
    csv += fmt::format("{},{},{},{},{},{},{},{},{},{},75,0.5,{},0.3,180,0.5,35.4,-97.6,{},{}\n",
                       utc, -cross, -along, along, cross, h, along, 5.0, 3.0, sigma_h(along),
                       75 * g, 350 + h, seg);
    truth_csv += fmt::format("{},{},{},{},{},{},{},0,0,0,75,0,{},0,180,0,35.4,-97.6,{},{}\n", utc,
                             -cross * 0.9, -along, along, cross * 0.9, h * 1.02, along, 75 * g,
                             350 + h, seg);
  }
  const double margin = g - min_g;
  std::vector<std::string> failed;
  if (margin < 0) failed.push_back("gradient_0_2nm");
  if (spec.turn_figure) failed.push_back("turn_height");
  const std::string verdict = failed.empty() ? "pass" : "fail";
  nlohmann::ordered_json figures = nlohmann::ordered_json::array();
  const auto figure = [&](std::string key, std::string label, std::string unit, double value,
                          double sigma, double limit, double m, std::string v, double at_along,
                          double at_height) {
    figures.push_back({{"key", key},
                       {"label", label},
                       {"unit", unit},
                       {"value", value},
                       {"sigma", sigma},
                       {"limit", Nullable(limit)},
                       {"margin", Nullable(m)},
                       {"margin_sigma", 0.0005},
                       {"verdict", v},
                       {"note", "fixture & <test>"},
                       {"at_along_m", at_along},
                       {"at_height_m", at_height},
                       {"at_utc", nullptr}});
  };
  const double nan = std::nan("");
  figure("liftoff_along", "Lift-off before the DER", "m", -300, 20, nan, nan, "info", -300, 0);
  figure("der_crossing_height", "Height at the DER", "m", height(0), 2, 35 * kFt,
         height(0) - 35 * kFt, "pass", 0, height(0));
  figure("gradient_0_2nm", "Climb gradient 0-2 NM", "m/m", g, 0.0008, min_g, margin,
         margin >= 0 ? "pass" : "fail", 2 * kNm, height(2 * kNm));
  figure("obstacle_tower_vertical", "Vertical clearance over tower", "m", height(2500) - 45, 8, 0,
         height(2500) - 45, "pass", 2500, height(2500));
  if (spec.turn_figure)
    figure("turn_height", "Height at the first turn", "m", 100, 5, 400 * kFt, 100 - 400 * kFt,
           "fail", 3000, 100);

  const double half = 150, splay = std::tan(15 * M_PI / 180), len = 2 * kNm;
  nlohmann::ordered_json j = {
      {"format", "deptrack-analysis/1"},
      {"id", spec.id},
      {"criteria",
       {{"set", "terps"},
        {"name", "TERPS (Order 8260.3)"},
        {"der_crossing_height_m", 35 * kFt},
        {"min_gradient", min_g},
        {"gradient_origin_m", 35 * kFt},
        {"surface_origin_m", 0.0},
        {"surface_gradient", 1.0 / 40},
        {"surface_name", "40:1 OCS"},
        {"min_turn_height_m", 400 * kFt},
        {"area_half_width_m", half},
        {"area_splay_deg", 15}}},
      {"options", {{"decision_sigma", 3}}},
      {"runway",
       {{"name", "17R"},
        {"site", "KOKC"},
        {"length_m", 3000},
        {"elevation_offset_m", 0},
        {"departure_bearing_deg", 180},
        {"der", {{"lat_deg", 35.39}, {"lon_deg", -97.6}, {"h_ellipsoid_m", 350}}}}},
      {"geometry",
       {{"runway_enu_m", {{0, 3000}, {0, 0}}},
        {"climb_area_enu_m",
         {{half, 0}, {-half, 0}, {-(half + splay * len), -len}, {half + splay * len, -len}}},
        {"obstacles",
         {{{"name", "tower"},
           {"e_m", -300},
           {"n_m", -2500},
           {"along_m", 2500},
           {"cross_m", 300},
           {"height_m", 45}}}}}},
      {"track",
       {{"first_utc", spec.first_utc},
        {"last_utc", spec.first_utc},
        {"states", 201},
        {"starts_after_der", false},
        {"max_height_ft", height(4 * kNm) / kFt},
        {"max_track_distance_nm", 4}}},
      {"aircraft", {{"size_m", 39.5}, {"type", spec.aircraft}}},
      {"figures", figures},
      {"failed", failed},
      {"undecided", nlohmann::ordered_json::array()},
      {"verdict", verdict}};
  if (spec.truth) j["truth"] = {{"figures", figures}, {"verdict", verdict}};
  std::ofstream(dir / "analysis.json") << j.dump(2);
  std::ofstream(dir / "profile.csv") << csv;
  if (spec.truth) std::ofstream(dir / "truth_profile.csv") << truth_csv;
}

// Three departures over two days under `parent`: a pass with truth, a
// fail (150 ft/NM), and one the next day that climbs well (320 ft/NM) but
// turns too low, with an extra figure and strings that need escaping.
void WriteThree(const fs::path& parent) {
  WriteFixture(parent / "dep1", {"dep1", "2013-07-26T11:29:13.200000000Z", 250, true, false});
  WriteFixture(parent / "dep2", {"dep2", "2013-07-26T14:02:00.000000000Z", 150, false, false});
  WriteFixture(parent / "dep3", {"dep3 <b>&\"x\"", "2013-07-27T09:15:30.000000000Z", 320, false,
                                 true, "A320 <script>alert(1)</script>"});
}

std::string Slurp(const fs::path& p) { return testing::ReadFile(p.string()); }

// The message of the InputError `f` throws ("" when it throws none).
template <typename F>
std::string ErrorOf(F f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

using testing::Shell;
using testing::ShellRun;

// A real PNG: signature, at least `min_bytes`, decodable, `w`×`h`, and
// not blank (grey-level standard deviation well above zero).
void ExpectRealPng(const fs::path& p, int w, int h, std::uintmax_t min_bytes = 20000) {
  SCOPED_TRACE(p.string());
  ASSERT_TRUE(fs::exists(p));
  const std::string bytes = Slurp(p);
  ASSERT_GE(bytes.size(), 8u);
  EXPECT_EQ(bytes.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  EXPECT_GE(fs::file_size(p), min_bytes);
  const cv::Mat img = cv::imread(p.string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(img.empty());
  if (w > 0) {
    EXPECT_EQ(img.cols, w);
  }
  if (h > 0) {
    EXPECT_EQ(img.rows, h);
  }
  cv::Scalar mean, stddev;
  cv::meanStdDev(img, mean, stddev);
  EXPECT_GT(stddev[0], 15.0) << "looks blank (mean " << mean[0] << ")";
  // Mostly white paper with ink on it.
  EXPECT_GT(mean[0], 150.0);
  EXPECT_LT(mean[0], 254.0);
}

void ExpectSvg(const fs::path& p) {
  SCOPED_TRACE(p.string());
  ASSERT_TRUE(fs::exists(p));
  const std::string s = Slurp(p);
  EXPECT_NE(s.find("<svg"), std::string::npos);
  EXPECT_NE(s.find("</svg>"), std::string::npos);
  EXPECT_GT(s.size(), 5000u);
}

TEST(ReportRead, ReadsAFixtureFolder) {
  testing::TempDir tmp;
  WriteFixture(tmp.path() / "d", {"d", "2013-07-26T11:29:13.2Z", 250, true, false});
  const Departure d = report::ReadDeparture((tmp.path() / "d").string());
  EXPECT_EQ(d.id, "d");
  EXPECT_EQ(d.Day(), "2013-07-26");
  EXPECT_EQ(d.runway, "17R");
  EXPECT_EQ(d.site, "KOKC");
  EXPECT_EQ(d.aircraft_type, "B738");
  EXPECT_EQ(d.verdict, "pass");
  EXPECT_NEAR(d.criteria.min_gradient, Gradient(200), 1e-12);
  EXPECT_EQ(d.criteria.surface_name, "40:1 OCS");
  ASSERT_EQ(d.runway_enu_m.size(), 2u);
  EXPECT_EQ(d.climb_area_enu_m.size(), 4u);
  ASSERT_EQ(d.obstacles.size(), 1u);
  EXPECT_EQ(d.obstacles[0].name, "tower");
  ASSERT_EQ(d.profile.size(), 201u);
  EXPECT_EQ(d.truth_profile.size(), 201u);
  ASSERT_TRUE(d.truth.has_value());
  const auto* g = d.FindFigure("gradient_0_2nm");
  ASSERT_NE(g, nullptr);
  EXPECT_NEAR(g->value, Gradient(250), 1e-12);
  const auto* lift = d.FindFigure("liftoff_along");
  ASSERT_NE(lift, nullptr);
  EXPECT_TRUE(std::isnan(lift->margin));  // null in the file
  // The last sample: 4 NM out, 250 ft/NM from 300 m before the DER.
  EXPECT_NEAR(d.profile.back().track_distance_m, 4 * kNm, 1e-6);
  EXPECT_NEAR(d.profile.back().height_m, (4 * kNm + 300) * Gradient(250), 1e-6);
  EXPECT_EQ(d.profile.back().segment, "climb");
}

TEST(ReportRead, ErrorsNameTheFileAndKeyOrLine) {
  testing::TempDir tmp;
  const fs::path d = tmp.path() / "d";
  const std::string folder = d.string();
  const auto read = [&] { report::ReadDeparture(folder); };

  fs::create_directories(d);
  std::string e = ErrorOf(read);
  EXPECT_NE(e.find((d / "analysis.json").string()), std::string::npos) << e;

  WriteFixture(d, {"d", "2013-07-26T11:29:13.2Z"});
  const std::string good = Slurp(d / "analysis.json");

  std::ofstream(d / "analysis.json") << "{\n  \"format\": \"deptrack-analysis/1\",\n  \"id\": ]\n}";
  e = ErrorOf(read);
  EXPECT_NE(e.find("analysis.json:3: not valid JSON"), std::string::npos) << e;

  auto j = nlohmann::json::parse(good);
  j["criteria"].erase("min_gradient");
  std::ofstream(d / "analysis.json") << j.dump();
  e = ErrorOf(read);
  EXPECT_NE(e.find("analysis.json: key 'criteria.min_gradient': missing"), std::string::npos) << e;

  j = nlohmann::json::parse(good);
  j["figures"][2]["value"] = "steep";
  std::ofstream(d / "analysis.json") << j.dump();
  e = ErrorOf(read);
  EXPECT_NE(e.find("key 'figures[2].value': not a number"), std::string::npos) << e;

  j = nlohmann::json::parse(good);
  j["format"] = "deptrack-analysis/9";
  std::ofstream(d / "analysis.json") << j.dump();
  e = ErrorOf(read);
  EXPECT_NE(e.find("key 'format'"), std::string::npos) << e;

  std::ofstream(d / "analysis.json") << good;
  EXPECT_EQ(ErrorOf(read), "");

  // profile.csv: a bad number on line 3, a missing column, a missing file.
  const std::string csv = Slurp(d / "profile.csv");
  std::string bad = csv;
  const size_t line3 = bad.find('\n', bad.find('\n') + 1) + 1;
  const size_t c1 = bad.find(',', line3), c2 = bad.find(',', c1 + 1);
  bad.replace(c1 + 1, c2 - c1 - 1, "12x");  // e_m
  std::ofstream(d / "profile.csv") << bad;
  e = ErrorOf(read);
  EXPECT_NE(e.find("profile.csv:3: column 'e_m': '12x' is not a number"), std::string::npos) << e;

  std::ofstream(d / "profile.csv") << "utc,e_m,n_m\n2013-07-26T11:00:00Z,1,2\n";
  e = ErrorOf(read);
  EXPECT_NE(e.find("profile.csv:1: header has no column 'along_m'"), std::string::npos) << e;

  fs::remove(d / "profile.csv");
  e = ErrorOf(read);
  EXPECT_NE(e.find((d / "profile.csv").string()), std::string::npos) << e;

  // A path that is not there at all.
  e = ErrorOf([&] { report::FindDepartureFolders((tmp.path() / "nope").string()); });
  EXPECT_NE(e.find("nope: no such file or folder"), std::string::npos) << e;
}

TEST(ReportPlots, PlanAndProfileAreRealPngAndSvg) {
  testing::TempDir tmp;
  WriteThree(tmp.path() / "in");
  const Departure d = report::ReadDeparture((tmp.path() / "in" / "dep1").string());
  const report::PlotOptions o{1000, 700};
  const auto plan = report::PlotPlan(d, (tmp.path() / "out").string(), o);
  const auto profile = report::PlotProfile(d, (tmp.path() / "out").string(), o);
  EXPECT_EQ(plan.png, (tmp.path() / "out" / "plan.png").string());
  EXPECT_EQ(profile.svg, (tmp.path() / "out" / "profile.svg").string());
  for (const auto& f : {plan, profile}) {
    ExpectRealPng(f.png, 1000, 700);
    ExpectSvg(f.svg);
  }
  // Nothing but the four plots (no temporary files left behind).
  int n = 0;
  for (const auto& e : fs::directory_iterator(tmp.path() / "out")) {
    EXPECT_NE(e.path().filename().string().front(), '.') << e.path();
    ++n;
  }
  EXPECT_EQ(n, 4);
}

TEST(ReportSummary, OneRowPerDepartureAndAStableColumnSet) {
  testing::TempDir tmp;
  WriteThree(tmp.path());
  std::vector<Departure> deps;
  for (const auto& f : report::FindDepartureFolders(tmp.path().string()))
    deps.push_back(report::ReadDeparture(f));
  ASSERT_EQ(deps.size(), 3u);
  EXPECT_EQ(deps[0].id, "dep1");  // sorted by folder

  const std::vector<std::string> keys = {"der_crossing_height", "gradient_0_2nm", "liftoff_along",
                                         "obstacle_tower_vertical", "turn_height"};
  EXPECT_EQ(report::FigureKeys(deps), keys);

  const std::string csv = report::SummaryCsv(deps);
  std::vector<std::string> lines;
  for (size_t s = 0, e; (e = csv.find('\n', s)) != std::string::npos; s = e + 1)
    lines.push_back(csv.substr(s, e - s));
  ASSERT_EQ(lines.size(), 4u) << csv;
  std::string expected_header = "id,first_utc,runway,aircraft,verdict";
  for (const auto& k : keys)
    expected_header += fmt::format(",{0}_value,{0}_sigma,{0}_margin,{0}_verdict", k);
  EXPECT_EQ(lines[0], expected_header);
  const auto cells = [](const std::string& line) {
    // No field of rows 1 and 2 is quoted.
    std::vector<std::string> out;
    size_t s = 0;
    while (true) {
      const size_t e = line.find(',', s);
      out.push_back(line.substr(s, e - s));
      if (e == std::string::npos) break;
      s = e + 1;
    }
    return out;
  };
  const auto row1 = cells(lines[1]), row2 = cells(lines[2]);
  ASSERT_EQ(row1.size(), 5 + 4 * keys.size());
  ASSERT_EQ(row2.size(), 5 + 4 * keys.size());
  EXPECT_EQ(row1[0], "dep1");
  EXPECT_EQ(row1[2], "17R");
  EXPECT_EQ(row1[3], "B738");
  EXPECT_EQ(row1[4], "pass");
  EXPECT_EQ(row2[4], "fail");
  // gradient_0_2nm is the second key: value, sigma, margin, verdict.
  EXPECT_NEAR(std::stod(row2[5 + 4]), Gradient(150), 1e-12);
  EXPECT_EQ(row2[5 + 4 + 3], "fail");
  EXPECT_LT(std::stod(row2[5 + 4 + 2]), 0);
  // liftoff_along's margin is null: an empty cell. turn_height only in dep3.
  EXPECT_EQ(row1[5 + 8 + 2], "");
  EXPECT_EQ(row1[5 + 16], "");
  EXPECT_EQ(row1[5 + 16 + 3], "");
  // The third row's id and aircraft hold quotes and commas-free markup:
  // quoted (RFC 4180) because of the quotes.
  EXPECT_EQ(lines[3].rfind("\"dep3 <b>&\"\"x\"\"\",2013-07-27", 0), 0u) << lines[3];

  const auto j = report::SummaryJson(deps);
  EXPECT_EQ(j["format"], "deptrack-report-summary/1");
  EXPECT_EQ(j["columns"].size(), keys.size());
  ASSERT_EQ(j["departures"].size(), 3u);
  EXPECT_EQ(j["departures"][1]["day"], "2013-07-26");
  EXPECT_EQ(j["departures"][2]["day"], "2013-07-27");
  EXPECT_TRUE(j["departures"][0]["figures"]["liftoff_along"]["margin"].is_null());
  EXPECT_EQ(j["departures"][1]["failed"], nlohmann::json::array({"gradient_0_2nm"}));
}

// The page in a real browser: every <img> loads, none is broken, and the
// screenshot of the page is not blank.
TEST(ReportHtml, EveryImageLoadsInHeadlessChromium) {
  const std::string chromium = "/usr/bin/chromium";
  ASSERT_TRUE(fs::exists(chromium)) << chromium
                                    << " is missing: tools/setup.sh installs it (package "
                                       "chromium); this test needs a real browser";
  testing::TempDir tmp;
  WriteThree(tmp.path() / "in");
  std::vector<Departure> deps;
  for (const auto& f : report::FindDepartureFolders((tmp.path() / "in").string()))
    deps.push_back(report::ReadDeparture(f));
  const fs::path out = tmp.path() / "report";
  const auto r = report::WriteReport(deps, {out.string(), {900, 600}});

  // 3 × (plan, profile) + 2 days + margins of the 4 figures with one.
  EXPECT_EQ(r.images, 3 * 2 + 2 + 4);
  for (const char* f : {"summary.csv", "summary.json", "index.html", "profiles_2013-07-26.png",
                        "profiles_2013-07-27.svg", "margin_gradient_0_2nm.png",
                        "margin_turn_height.png", "dep1/plan.png", "dep2/profile.svg"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  EXPECT_FALSE(fs::exists(out / "margin_liftoff_along.png"));  // "info": no margin
  ExpectRealPng(out / "profiles_2013-07-26.png", 900, 600);
  ExpectRealPng(out / "margin_gradient_0_2nm.png", 900, 600, 10000);

  const std::string html = Slurp(out / "index.html");
  int img_tags = 0;
  for (size_t p = 0; (p = html.find("<img ", p)) != std::string::npos; ++p) ++img_tags;
  EXPECT_EQ(img_tags, r.images);
  // Strings from the data are escaped.
  EXPECT_EQ(html.find("<script>alert"), std::string::npos);
  EXPECT_NE(html.find("A320 &lt;script&gt;alert(1)&lt;/script&gt;"), std::string::npos);
  EXPECT_NE(html.find("dep3 &lt;b&gt;&amp;&quot;x&quot;"), std::string::npos);
  EXPECT_NE(html.find("fixture &amp; &lt;test&gt;"), std::string::npos);

  const std::string flags =
      "--headless --no-sandbox --disable-gpu --disable-quic --no-first-run "
      "--disable-background-networking --disable-component-update --disable-sync "
      "--virtual-time-budget=10000";
  const std::string url = "file://" + fs::absolute(out / "index.html").string();
  testing::TempDir profile1, profile2;
  const ShellRun dom =
      Shell(fmt::format("timeout 60 {} {} --user-data-dir={} --dump-dom '{}' 2>{}", chromium, flags,
                        profile1.path().string(), url, (tmp.path() / "chromium_dom.log").string()));
  ASSERT_EQ(dom.exit_code, 0) << Slurp(tmp.path() / "chromium_dom.log");
  // The value of an attribute the page's script set on <body> ("" if absent).
  const auto attribute = [&](const std::string& name) {
    const std::string key = name + "=\"";
    const size_t at = dom.output.find(key);
    if (at == std::string::npos) return std::string();
    const size_t from = at + key.size();
    return dom.output.substr(from, dom.output.find('"', from) - from);
  };
  const std::string loaded = attribute("data-images-loaded");
  ASSERT_FALSE(loaded.empty()) << "the page's script did not run:\n" << dom.output.substr(0, 2000);
  EXPECT_EQ(std::stoi(loaded), img_tags);
  EXPECT_EQ(attribute("data-images-broken"), "0");

  const fs::path shot = tmp.path() / "screenshot.png";
  const ShellRun s = Shell(fmt::format(
      "timeout 60 {} {} --user-data-dir={} --screenshot={} --window-size=1280,2000 '{}' 2>{}",
      chromium, flags, profile2.path().string(), shot.string(), url,
      (tmp.path() / "chromium_shot.log").string()));
  ASSERT_EQ(s.exit_code, 0) << Slurp(tmp.path() / "chromium_shot.log");
  ExpectRealPng(shot, 1280, 2000);
}

TEST(ReportCommand, ExitCodes) {
  testing::TempDir tmp;
  WriteThree(tmp.path() / "in");
  const std::string bin = DEPTRACK_BINARY;
  const std::string out = (tmp.path() / "out").string();
  ShellRun r = Shell(bin + " report " + (tmp.path() / "in").string() + " --out " + out +
                     " --width 640 --height 480 2>&1");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("3 departures reported"), std::string::npos) << r.output;
  EXPECT_TRUE(fs::exists(tmp.path() / "out" / "index.html"));

  r = Shell(bin + " report " + (tmp.path() / "missing").string() + " --out " + out + " 2>&1");
  EXPECT_EQ(r.exit_code, 66) << r.output;
  EXPECT_NE(r.output.find("missing: no such file or folder"), std::string::npos) << r.output;

  std::ofstream(tmp.path() / "in" / "dep2" / "analysis.json") << "{ not json";
  r = Shell(bin + " report " + (tmp.path() / "in").string() + " --out " + out + " 2>&1");
  EXPECT_EQ(r.exit_code, 65) << r.output;
  EXPECT_NE(r.output.find("dep2/analysis.json:1: not valid JSON"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("2 departures reported"), std::string::npos) << r.output;
}

}  // namespace
}  // namespace deptrack
