#pragma once
// The service's one configuration file (`deptrack run --config FILE`), TOML:
//
//   [service]    site, data_dir, status_file, status_interval_s, ready_timeout_s,
//                http_address, http_port
//   [hours]      time_zone, start, end (the daily operating window, local time)
//   [pipeline], [tracker], [association], [fusion], [triangulation],
//   [departure], [sigma]
//                what is computed: the tables replay reads too, the same
//                way (pipeline/computation.hpp)
//   [[camera]]   name, url, calibration, and the live source's timeouts
//   [side_camera] (optional) name, url, width, height, the live source's
//                timeouts, frames, frames_before, every, slack_frames,
//                jpeg_quality, clock_offset_s
//   [outbox]     (optional) url, credentials, ... (src/outbox/config.cpp;
//                README "The outbox")
//
// Every key is checked when the file is loaded: unknown keys, wrong types
// and values out of range are ConfigError naming the file, line, table and
// key. Relative paths are relative to the configuration file's folder.
// LoadServiceConfig reads only this file; LoadServiceSetup then reads the
// site and calibration files it names and checks them against each other.

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "deptrack/camera/calibration_file.hpp"
#include "deptrack/outbox/outbox.hpp"
#include "deptrack/pipeline/computation.hpp"
#include "deptrack/pipeline/side_camera.hpp"
#include "deptrack/site/site.hpp"
#include "deptrack/track/tracker.hpp"
#include "deptrack/video/live_source.hpp"

namespace deptrack::service {

// The daily operating window in local time (daylight saving included: the
// zone's rules from the system's tz database). start == end: always on.
struct OperatingHours {
  std::string time_zone;  // IANA name ("America/Chicago"); empty: the system's zone
  int start_min = 0;      // minutes after local midnight
  int end_min = 0;        // end < start: the window spans midnight
  bool Always() const { return start_min == end_min; }
};

struct CameraConfig {
  video::LiveSourceOptions source;  // name, url, timeouts (size from the calibration)
  std::string calibration;          // the calibration file
};

// The side camera: not calibrated, only recorded (a burst of colour frames
// around each departure's start, for identifying the aircraft).
struct SideCameraConfig {
  video::LiveSourceOptions source;  // keep_color; size from width × height
  pipeline::SideCameraOptions burst;
};

struct ServiceConfig {
  std::string file;  // where it was read from
  std::string text;  // as read
  std::string site;
  std::string data_dir;
  std::string status_file;  // default <data_dir>/status.json
  double status_interval_s = 1.0;
  double ready_timeout_s = 30.0;
  std::string http_address = "127.0.0.1";  // the health endpoint (no authentication)
  int http_port = 8089;                    // 0: no endpoint
  OperatingHours hours;
  pipeline::Computation computation;  // run with Flow::kLive
  std::vector<CameraConfig> cameras;
  std::optional<SideCameraConfig> side_camera;
  std::optional<outbox::OutboxOptions> outbox;  // [outbox]: none, departures stay in their folder
  std::string effective;                        // every key's value in effect, as TOML
};

// The service configuration's own tables (the rest are the computation's).
const std::vector<std::string>& ServiceTables();

// Throws ConfigError (file:line:column: [table]: message) for anything
// wrong in the file itself.
ServiceConfig LoadServiceConfig(const std::string& path);

// The configuration with what its files hold: the site and each camera's
// calibration (checked against the site and for an image size).
struct ServiceSetup {
  ServiceConfig config;
  site::Site site;
  std::vector<camera::CameraCalibration> calibrations;  // the cameras' order
  outbox::Credentials outbox_credentials;               // with [outbox]: its credentials file
};
ServiceSetup LoadServiceSetup(const std::string& path);

// Whether local time `utc` is inside the window (tz database of the
// process: the zone is applied by ApplyTimeZone).
bool InOperatingHours(const OperatingHours& hours, TimeNs utc);
// Sets the process's local time zone to hours.time_zone (TZ); ConfigError
// when /usr/share/zoneinfo has no such zone.
void ApplyTimeZone(const OperatingHours& hours);
// "YYYY-MM-DD" of `utc` in local time: the day departures are counted by.
std::string LocalDay(TimeNs utc);

}  // namespace deptrack::service
