#pragma once
// The scenario matrix: installations and departures chosen so that together
// they cover the space deptrack must work in, not one tuned case. Each entry
// is a camera pair beside a runway (beside its start, so that the aircraft
// rolls past between the boxes; beside its middle; near its departure end),
// a sensor and lens, a frame rate, an aircraft type and departure shape, and
// a look (light, aircraft shading, sensor noise and its temporal behaviour,
// compression). The shipped KOKC site with its default departure is one of
// them. `deptrack simulate --matrix NAME` writes an entry's site file and
// data set; tools/bench_matrix.sh measures the tracker on all of them.
//
// Installations other than KOKC are synthetic: the site file is generated
// (runway ends, boxes, a common aim point for both cameras, all as surveyed
// points in ellipsoidal metres) and read back through the normal loader.

#include <optional>
#include <string>
#include <vector>

#include "deptrack/sim/scenario.hpp"

namespace deptrack::sim {

enum class BoxPlacement { kStart, kMiddle, kDepartureEnd };
std::string_view ToString(BoxPlacement p);  // "start", "middle", "end"

struct Installation {
  double origin_lat_deg = 47.0;
  double origin_lon_deg = 8.0;
  double elevation_m = 400.0;  // ellipsoidal height of the runway start
  double runway_heading_deg = 170.0;
  double runway_length_m = 3000.0;
  BoxPlacement placement = BoxPlacement::kStart;
  // Along the runway from its start to the boxes' midpoint; < 0: from the
  // placement (start 150 m, middle half the length, end 250 m before the
  // departure end).
  double box_along_m = -1.0;
  double baseline_m = 150.0;
  // true: one box each side of the centreline (the aircraft passes between
  // them); false: both on the left, `lateral_m` and lateral_m + baseline
  // from the centreline.
  bool straddle = true;
  double lateral_m = 80.0;
  // Both cameras are aimed at one point of the departure path this far
  // (horizontally) beyond the boxes' midpoint, at the nominal path's height
  // there times aim_height_factor.
  double aim_range_m = 2000.0;
  double aim_height_factor = 0.8;
  double mount_height_m = 3.0;
  int image_width = 640;
  int image_height = 480;
  double pixel_pitch_um = 5.0;
  double focal_px = 8330.0;
  std::string Validate() const;  // empty when valid, else names the field
};

struct MatrixEntry {
  std::string name;
  std::string description;
  // nullopt: the shipped config/kokc_17r.toml.
  std::optional<Installation> installation;
  ScenarioOptions scenario;  // departure (custom) and frame rate
  DepartureVideoOptions video;
  bool distractor = false;  // measured for false departures, not for accuracy
};

// The entries (at least twelve), KOKC's default first.
const std::vector<MatrixEntry>& ScenarioMatrix();
// The entry named `name`; ConfigError listing the names when there is none.
const MatrixEntry& MatrixEntryByName(const std::string& name);

// The site file of a synthetic installation for this departure (the aim
// point follows the departure's nominal path), as TOML that site::SiteFromToml
// reads. Throws ConfigError when the installation does not Validate().
std::string InstallationSiteToml(const std::string& name, const Installation& inst,
                                 const DepartureSpec& departure);

// One line per entry: name, placement, baseline, sensor, focal length,
// frame rate, aircraft, departure, look.
std::string DescribeMatrix();

}  // namespace deptrack::sim
