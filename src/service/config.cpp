#include "deptrack/service/config.hpp"

#include <fmt/format.h>
#include <toml++/toml.h>

#include <algorithm>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <set>
#include <sstream>

#include "core/toml_reader.hpp"
#include "deptrack/calib/site_consistency.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"
#include "outbox/config.hpp"

namespace deptrack::service {
namespace {

namespace fs = std::filesystem;

// "HH:MM" → minutes after midnight.
int ParseClock(const TomlOptionReader& r, std::string_view key, const std::string& text) {
  int h = -1, m = -1;
  char colon = 0;
  std::istringstream in(text);
  in >> h >> colon >> m;
  if (!in || colon != ':' || !in.eof() || h < 0 || h > 24 || m < 0 || m > 59 || (h == 24 && m))
    r.FailAt(key, fmt::format("key '{}' = \"{}\" is not a time of day \"HH:MM\" (00:00 to 24:00)",
                              key, text));
  return h * 60 + m;
}

// The keys of a live camera's connection, common to [[camera]] and
// [side_camera].
void ReadSourceKeys(TomlOptionReader& r, video::LiveSourceOptions& s) {
  r.String("name", s.name);
  r.String("url", s.url);
  r.Number("open_timeout_s", s.open_timeout_s);
  r.Number("stall_after_s", s.stall_after_s);
  r.Number("frozen_after_s", s.frozen_after_s);
  r.Number("backoff_initial_s", s.backoff_initial_s);
  r.Number("backoff_max_s", s.backoff_max_s);
  r.String("rtsp_transport", s.rtsp_transport);
  r.String("v4l2_format", s.v4l2_format);
  r.Number("latency_ms", s.latency_ms);
}

// [side_camera]: what it is, and its burst.
SideCameraConfig ReadSideCamera(const toml::table& t, const std::string& path,
                                const std::set<std::string>& stereo_names, toml::table& echo) {
  TomlOptionReader r(t, path, "side_camera");
  r.EchoTo(&echo);
  SideCameraConfig c;
  auto& s = c.source;
  auto& b = c.burst;
  s.name = "side";
  ReadSourceKeys(r, s);
  r.Int("width", s.size.width);
  r.Int("height", s.size.height);
  r.Int("frames", b.frames);
  r.Int("frames_before", b.frames_before);
  r.Int("every", b.every);
  r.Int("slack_frames", b.slack_frames);
  r.Int("jpeg_quality", b.jpeg_quality);
  r.Number("clock_offset_s", b.clock_offset_s);
  r.RejectUnknown();
  if (s.url.empty()) r.Fail(t.source(), "key 'url' is required");
  if (s.size.width < 16 || s.size.width > 8192)
    r.FailAt("width", "key 'width' (the side camera's image width, px) must be in [16, 8192]");
  if (s.size.height < 16 || s.size.height > 8192)
    r.FailAt("height", "key 'height' (the side camera's image height, px) must be in [16, 8192]");
  if (stereo_names.count(s.name))
    r.FailAt("name", fmt::format("side camera '{}' has the name of a [[camera]]", s.name));
  s.keep_color = true;
  s.plane = video::Plane::kGray;  // only its frozen-picture check looks at it
  if (const auto why = s.Validate(); !why.empty()) r.Fail(t.source(), why);
  b.name = s.name;
  r.Check(b.Validate());
  echo.insert_or_assign("url", video::RedactUrl(s.url));
  return c;
}

}  // namespace

const std::vector<std::string>& ServiceTables() {
  static const std::vector<std::string> kTables = {"service", "hours", "camera", "side_camera",
                                                   "outbox"};
  return kTables;
}

ServiceConfig LoadServiceConfig(const std::string& path) {
  ServiceConfig c;
  c.file = path;
  c.text = files::ReadTextFile(path, "service configuration", files::kMaxConfigBytes,
                               files::Kind::kConfig);
  const toml::table doc = ParseTomlConfig(c.text, path);
  for (auto&& [key, node] : doc) {
    const auto& own = ServiceTables();
    const auto& computation = pipeline::ComputationTables();
    if (std::find(own.begin(), own.end(), key.str()) == own.end() &&
        std::find(computation.begin(), computation.end(), key.str()) == computation.end())
      throw ConfigError(fmt::format(
          "{}: unknown table '{}' (known: [service], [hours], [[camera]], [side_camera], "
          "[outbox], [{}])",
          Where(path, key.source()), key.str(), fmt::join(computation, "], [")));
  }
  toml::table effective;
  const toml::table empty;

  {  // [service]
    const toml::table* t = SubTable(doc, "service", path);
    if (!t) throw ConfigError(path + ": no [service] table (site and data_dir are required)");
    TomlOptionReader r(*t, path, "service");
    toml::table echo;
    r.EchoTo(&echo);
    r.String("site", c.site);
    r.String("data_dir", c.data_dir);
    r.String("status_file", c.status_file);
    r.Number("status_interval_s", c.status_interval_s);
    r.Number("ready_timeout_s", c.ready_timeout_s);
    r.String("http_address", c.http_address);
    r.Int("http_port", c.http_port);
    r.RejectUnknown();
    if (c.site.empty()) r.Fail(r.source(), "key 'site' (the site file) is required");
    if (c.data_dir.empty()) r.Fail(r.source(), "key 'data_dir' (where departures go) is required");
    if (!(c.status_interval_s >= 0.1 && c.status_interval_s <= 60))
      r.FailAt("status_interval_s", "key 'status_interval_s' must be in [0.1, 60] s");
    if (!(c.ready_timeout_s >= 0 && c.ready_timeout_s <= 3600))
      r.FailAt("ready_timeout_s", "key 'ready_timeout_s' must be in [0, 3600] s");
    if (c.http_port < 0 || c.http_port > 65535)
      r.FailAt("http_port", "key 'http_port' must be in [0, 65535] (0: no endpoint)");
    if (c.http_port != 0 && c.http_address.empty())
      r.FailAt("http_address", "key 'http_address' must name an address");
    c.site = files::ResolveFrom(path, c.site);
    c.data_dir = files::ResolveFrom(path, c.data_dir);
    c.status_file = c.status_file.empty() ? (fs::path(c.data_dir) / "status.json").string()
                                          : files::ResolveFrom(path, c.status_file);
    echo.insert_or_assign("site", c.site);
    echo.insert_or_assign("data_dir", c.data_dir);
    echo.insert_or_assign("status_file", c.status_file);
    effective.insert("service", std::move(echo));
  }
  {  // [hours]
    const toml::table* t = SubTable(doc, "hours", path);
    TomlOptionReader r(t ? *t : empty, path, "hours");
    toml::table echo;
    r.EchoTo(&echo);
    std::string start = "00:00", end = "00:00";
    r.String("time_zone", c.hours.time_zone);
    r.String("start", start);
    r.String("end", end);
    r.RejectUnknown();
    c.hours.start_min = ParseClock(r, "start", start);
    c.hours.end_min = ParseClock(r, "end", end);
    if (!c.hours.time_zone.empty()) {
      const fs::path zone = fs::path("/usr/share/zoneinfo") / c.hours.time_zone;
      if (c.hours.time_zone.find("..") != std::string::npos || !fs::is_regular_file(zone))
        r.FailAt("time_zone",
                 fmt::format("key 'time_zone' = \"{}\" is not a zone of the tz database "
                             "(/usr/share/zoneinfo; e.g. \"America/Chicago\")",
                             c.hours.time_zone));
    }
    effective.insert("hours", std::move(echo));
  }
  // [pipeline], [tracker], [association], [fusion], [triangulation],
  // [departure], [sigma]: what is computed, read as replay reads it.
  c.computation = pipeline::ReadComputation(doc, path, &effective);
  {  // [[camera]]
    const toml::node* n = doc.get("camera");
    if (n == nullptr || !n->is_array_of_tables())
      throw ConfigError(fmt::format(
          "{}: the cameras are [[camera]] tables (name, url, calibration), at least two",
          n ? Where(path, n->source()) : path));
    toml::array echo_cameras;
    std::set<std::string> names;
    for (const toml::node& cam : *n->as_array()) {
      const toml::table& t = *cam.as_table();
      TomlOptionReader r(t, path, "camera");
      toml::table echo;
      r.EchoTo(&echo);
      CameraConfig cc;
      auto& s = cc.source;
      ReadSourceKeys(r, s);
      r.String("calibration", cc.calibration);
      r.RejectUnknown();
      if (s.name.empty()) r.Fail(t.source(), "key 'name' is required");
      if (!names.insert(s.name).second)
        r.FailAt("name", fmt::format("camera '{}' is configured twice", s.name));
      if (s.url.empty())
        r.Fail(t.source(), fmt::format("camera '{}': key 'url' is required", s.name));
      if (cc.calibration.empty())
        r.Fail(t.source(), fmt::format("camera '{}': key 'calibration' is required", s.name));
      s.plane = c.computation.plane;
      s.size = {1, 1};  // checked here with a placeholder; the calibration's replaces it
      if (const auto why = s.Validate(); !why.empty())
        r.Fail(t.source(), fmt::format("camera '{}': {}", s.name, why));
      cc.calibration = files::ResolveFrom(path, cc.calibration);
      echo.insert_or_assign("url", video::RedactUrl(s.url));
      echo.insert_or_assign("calibration", cc.calibration);
      echo_cameras.push_back(std::move(echo));
      c.cameras.push_back(std::move(cc));
    }
    if (c.cameras.size() < 2)
      throw ConfigError(fmt::format("{}: {} [[camera]] table(s); the stereo pair needs two",
                                    Where(path, n->source()), c.cameras.size()));
    effective.insert("camera", std::move(echo_cameras));
    if (const toml::table* side = SubTable(doc, "side_camera", path)) {
      toml::table echo;
      c.side_camera = ReadSideCamera(*side, path, names, echo);
      effective.insert("side_camera", std::move(echo));
    }
  }
  if (const toml::table* t = SubTable(doc, "outbox", path)) {
    toml::table echo;
    c.outbox = outbox::ReadOutboxTable(*t, path, c.data_dir, echo);
    effective.insert("outbox", std::move(echo));
  }
  std::ostringstream out;
  out << toml::toml_formatter(effective) << "\n";
  c.effective = out.str();
  return c;
}

ServiceSetup LoadServiceSetup(const std::string& path) {
  ServiceSetup s;
  s.config = LoadServiceConfig(path);
  // A file the configuration names that cannot be read is a configuration
  // error (exit 78: systemd does not restart into it again).
  const auto load = [&](const std::string& what, auto&& f) {
    try {
      return f();
    } catch (const InputError& e) {  // ConfigError too
      throw ConfigError(fmt::format("{}: {}: {}", path, what, e.what()));
    }
  };
  s.site = load("[service] site", [&] { return site::LoadSite(s.config.site); });
  if (s.config.outbox)
    s.outbox_credentials = load("[outbox] credentials", [&] {
      return outbox::ReadCredentials(s.config.outbox->server.credentials_file);
    });
  for (auto& cam : s.config.cameras) {
    camera::CameraCalibration cal = load(fmt::format("camera '{}' calibration", cam.source.name),
                                         [&] { return camera::LoadCalibration(cam.calibration); });
    if (cal.name != cam.source.name)
      throw ConfigError(fmt::format("{}: camera '{}' has the calibration of camera '{}' ({})", path,
                                    cam.source.name, cal.name, cam.calibration));
    calib::CheckCalibrationAgainstSite(cal, cam.calibration, s.site);
    cam.source.size = cal.image;
    s.calibrations.push_back(std::move(cal));
  }
  return s;
}

void ApplyTimeZone(const OperatingHours& hours) {
  if (hours.time_zone.empty()) return;
  if (!fs::is_regular_file(fs::path("/usr/share/zoneinfo") / hours.time_zone))
    throw ConfigError(fmt::format("time zone '{}' is not in the tz database", hours.time_zone));
  ::setenv("TZ", (":" + hours.time_zone).c_str(), 1);
  ::tzset();
}

namespace {
std::tm Local(TimeNs utc) {
  const std::time_t t = static_cast<std::time_t>(utc / kNsPerSecond);
  std::tm tm{};
  ::localtime_r(&t, &tm);
  return tm;
}
}  // namespace

bool InOperatingHours(const OperatingHours& hours, TimeNs utc) {
  if (hours.Always()) return true;
  const std::tm tm = Local(utc);
  const int m = tm.tm_hour * 60 + tm.tm_min;
  if (hours.start_min < hours.end_min) return m >= hours.start_min && m < hours.end_min;
  return m >= hours.start_min || m < hours.end_min;  // across midnight
}

std::string LocalDay(TimeNs utc) {
  const std::tm tm = Local(utc);
  return fmt::format("{:04d}-{:02d}-{:02d}", tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday);
}

}  // namespace deptrack::service
