// Reading config/landing.toml (see the header).
#include "deptrack/landing/config.hpp"

#include <fmt/format.h>

#include <cmath>

#include "core/toml_reader.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"

namespace deptrack::landing {

namespace {

void Check(bool ok, const std::string& source, const char* key, const char* what) {
  if (!ok) throw ConfigError(fmt::format("{}: {}: {}", source, key, what));
}

void ReadLighting(TomlOptionReader& r, LightingOptions& o) {
  r.ReadNumber("runway_length_ft", o.runway_length_ft);
  r.ReadNumber("edge_lights_half_width_ft", o.edge_lights_half_width_ft);
  r.ReadNumber("edge_spacing_ft", o.edge_spacing_ft);
  r.ReadNumber("centreline_first_ft", o.centreline_first_ft);
  r.ReadNumber("centreline_spacing_ft", o.centreline_spacing_ft);
  r.ReadBool("touchdown_zone", o.touchdown_zone);
  r.ReadNumber("tdz_first_ft", o.tdz_first_ft);
  r.ReadNumber("tdz_last_ft", o.tdz_last_ft);
  r.ReadNumber("tdz_row_spacing_ft", o.tdz_row_spacing_ft);
  r.ReadNumber("tdz_inner_offset_ft", o.tdz_inner_offset_ft);
  r.ReadNumber("tdz_light_spacing_ft", o.tdz_light_spacing_ft);
  r.ReadInt("tdz_lights_per_side", o.tdz_lights_per_side);
  r.ReadNumber("threshold_bar_setback_ft", o.threshold_bar_setback_ft);
  r.ReadNumber("threshold_bar_spacing_ft", o.threshold_bar_spacing_ft);
  r.ReadNumber("threshold_bar_extension_ft", o.threshold_bar_extension_ft);
  r.ReadNumber("approach_length_ft", o.approach_length_ft);
  r.ReadNumber("approach_bar_spacing_ft", o.approach_bar_spacing_ft);
  r.ReadInt("approach_bar_lights", o.approach_bar_lights);
  r.ReadNumber("approach_bar_light_spacing_ft", o.approach_bar_light_spacing_ft);
  r.ReadNumber("crossbar_distance_ft", o.crossbar_distance_ft);
  r.ReadInt("crossbar_lights_per_side", o.crossbar_lights_per_side);
  r.ReadNumber("crossbar_light_spacing_ft", o.crossbar_light_spacing_ft);
  r.ReadNumber("wing_bar_distance_ft", o.wing_bar_distance_ft);
  r.ReadNumber("terminating_bar_distance_ft", o.terminating_bar_distance_ft);
  r.ReadInt("terminating_side_lights", o.terminating_side_lights);
  r.ReadNumber("terminating_side_offset_ft", o.terminating_side_offset_ft);
  r.ReadNumber("approach_light_height_ft", o.approach_light_height_ft);
}

}  // namespace

void ValidateScenario(const Scenario& s, const std::string& source) {
  const LightingOptions& l = s.lighting;
  const auto spacing = [](double v) { return v == 0.0 || (v >= 1.0 && v <= 10000.0); };
  Check(l.runway_length_ft >= 0 && l.runway_length_ft <= 20000, source, "lighting.runway_length_ft",
        "must be in [0, 20000] ft");
  Check(l.edge_lights_half_width_ft > 0 && l.edge_lights_half_width_ft <= 500, source,
        "lighting.edge_lights_half_width_ft", "must be in (0, 500] ft");
  Check(spacing(l.edge_spacing_ft), source, "lighting.edge_spacing_ft",
        "must be 0 (no edge lights) or in [1, 10000] ft");
  Check(spacing(l.centreline_spacing_ft), source, "lighting.centreline_spacing_ft",
        "must be 0 (none) or in [1, 10000] ft");
  Check(spacing(l.tdz_row_spacing_ft), source, "lighting.tdz_row_spacing_ft",
        "must be 0 (none) or in [1, 10000] ft");
  Check(spacing(l.threshold_bar_spacing_ft), source, "lighting.threshold_bar_spacing_ft",
        "must be 0 (no threshold bar) or in [1, 10000] ft");
  Check(spacing(l.approach_bar_spacing_ft), source, "lighting.approach_bar_spacing_ft",
        "must be 0 (no approach lights) or in [1, 10000] ft");
  Check(l.approach_length_ft >= 0 && l.approach_length_ft <= 10000, source,
        "lighting.approach_length_ft", "must be in [0, 10000] ft");
  Check(l.approach_bar_lights >= 0 && l.approach_bar_lights <= 50, source,
        "lighting.approach_bar_lights", "must be in [0, 50]");
  Check(l.crossbar_lights_per_side >= 0 && l.crossbar_lights_per_side <= 50, source,
        "lighting.crossbar_lights_per_side", "must be in [0, 50]");
  Check(l.tdz_lights_per_side >= 0 && l.tdz_lights_per_side <= 20, source,
        "lighting.tdz_lights_per_side", "must be in [0, 20]");
  Check(l.terminating_side_lights >= 0 && l.terminating_side_lights <= 20, source,
        "lighting.terminating_side_lights", "must be in [0, 20]");
  Check(std::abs(l.approach_light_height_ft) <= 200, source, "lighting.approach_light_height_ft",
        "must be within ±200 ft");
  Check(l.approach_bar_light_spacing_ft > 0 && l.crossbar_light_spacing_ft > 0 &&
            l.tdz_light_spacing_ft > 0,
        source, "lighting.*_light_spacing_ft", "must be > 0");
  const CameraIntrinsics& c = s.camera;
  Check(c.width >= 16 && c.width <= 16384 && c.height >= 16 && c.height <= 16384, source,
        "camera.width/height", "must be in [16, 16384] px");
  Check(c.focal_px > 1 && c.focal_px < 1e6, source, "camera.focal_px", "must be in (1, 1e6) px");
  Check(std::isfinite(c.uc) && std::isfinite(c.vc), source, "camera.uc/vc", "must be finite");
  try {
    ValidateApproachOptions(s.approach, s.sensors);
  } catch (const ConfigError& e) {
    throw ConfigError(fmt::format("{}: {}", source, e.what()));
  }
  const EstimatorOptions& f = s.estimator;
  Check(f.w1 >= 0 && f.w1 <= 1 && f.w2 >= 0 && f.w2 <= 1 && f.w1 + f.w2 > 0, source, "filter.w1/w2",
        "must be in [0, 1], not both 0 (eq. 4.24)");
  Check(f.iterations >= 1 && f.iterations <= 50, source, "filter.iterations", "must be in [1, 50]");
  Check(f.initial_position_sigma_ft.minCoeff() > 0 && f.initial_velocity_sigma_fps > 0, source,
        "filter.initial_*_sigma", "must be > 0");
  Check(s.initial_error_ft.allFinite() && s.initial_error_ft.cwiseAbs().maxCoeff() < 20000, source,
        "start.error_*_ft", "must be within ±20000 ft");
  Check(std::abs(s.vii_yaw_deg) < 45, source, "approach.vii_yaw_deg", "must be within ±45°");
}

Scenario ScenarioFromToml(const std::string& text, const std::string& source_name) {
  const toml::table doc = ParseTomlConfig(text, source_name);
  Scenario s;
  static const char* const kTables[] = {"lighting", "light",  "camera", "approach",
                                        "sensors",  "filter", "start"};
  for (auto&& [key, node] : doc) {
    bool known = false;
    for (const char* t : kTables) known = known || key.str() == t;
    if (!known) {
      throw ConfigError(
          fmt::format("{}: unknown table '{}' (known: [lighting], [[light]], [camera], [approach], "
                      "[sensors], [filter], [start])",
                      Where(source_name, key.source()), key.str()));
    }
    if (key.str() != "light" && !node.is_table()) {
      throw ConfigError(fmt::format("{}: '{}' must be a table ([{}])",
                                    Where(source_name, key.source()), key.str(), key.str()));
    }
  }
  if (const toml::table* t = doc["lighting"].as_table()) {
    TomlOptionReader r(*t, source_name, "lighting");
    ReadLighting(r, s.lighting);
    r.RejectUnknown();
  }
  if (const toml::node* n = doc.get("light")) {
    const toml::array* arr = n->as_array();
    if (arr == nullptr || !arr->is_array_of_tables()) {
      throw ConfigError(fmt::format("{}: 'light' must be an array of tables ([[light]])",
                                    Where(source_name, n->source())));
    }
    for (const toml::node& e : *arr) {
      TomlOptionReader r(*e.as_table(), source_name, "light");
      double x = std::nan(""), y = std::nan(""), h = 0.0;
      r.ReadNumber("x_ft", x);
      r.ReadNumber("y_ft", y);
      r.ReadNumber("height_ft", h);
      r.RejectUnknown();
      if (!std::isfinite(x) || !std::isfinite(y)) {
        r.Fail(e.source(), "a [[light]] needs x_ft and y_ft (runway frame, ft)");
      }
      s.lighting.extra.push_back({Eigen::Vector3d(x, y, -h), LightKind::kExtra});
    }
  }
  if (const toml::table* t = doc["camera"].as_table()) {
    TomlOptionReader r(*t, source_name, "camera");
    r.ReadInt("width", s.camera.width);
    r.ReadInt("height", s.camera.height);
    r.ReadNumber("focal_px", s.camera.focal_px);
    s.camera.uc = 0.5 * s.camera.width;
    s.camera.vc = 0.5 * s.camera.height;
    r.ReadNumber("uc", s.camera.uc);
    r.ReadNumber("vc", s.camera.vc);
    r.RejectUnknown();
  }
  if (const toml::table* t = doc["approach"].as_table()) {
    TomlOptionReader r(*t, source_name, "approach");
    ApproachOptions& a = s.approach;
    r.ReadNumber("start_along_ft", a.start_along_ft);
    r.ReadNumber("start_cross_ft", a.start_cross_ft);
    r.ReadNumber("start_height_ft", a.start_height_ft);
    r.ReadNumber("speed_fps", a.speed_fps);
    r.ReadNumber("sink_fps", a.sink_fps);
    r.ReadNumber("yaw_deg", a.yaw_deg);
    r.ReadNumber("pitch_deg", a.pitch_deg);
    r.ReadNumber("roll_deg", a.roll_deg);
    r.ReadNumber("frame_rate_hz", a.frame_rate_hz);
    r.ReadNumber("accel_psd", a.accel_psd);
    r.ReadNumber("angular_accel_psd", a.angular_accel_psd);
    r.ReadNumber("end_height_ft", a.end_height_ft);
    r.ReadNumber("vii_yaw_deg", s.vii_yaw_deg);
    r.RejectUnknown();
  }
  if (const toml::table* t = doc["sensors"].as_table()) {
    TomlOptionReader r(*t, source_name, "sensors");
    SensorOptions& o = s.sensors;
    r.ReadNumber("pixel_sigma_px", o.pixel_sigma_px);
    r.ReadBool("quantise", o.quantise);
    r.ReadNumber("missing_fraction", o.missing_fraction);
    r.ReadNumber("altimeter_sigma_ft", o.altimeter_sigma_ft);
    r.ReadNumber("gps_rate_hz", o.gps_rate_hz);
    r.ReadNumber("gps_sigma_ft", o.gps_sigma_ft);
    r.ReadNumber("gps_bias_max_ft", o.gps_bias_max_ft);
    r.RejectUnknown();
  }
  if (const toml::table* t = doc["filter"].as_table()) {
    TomlOptionReader r(*t, source_name, "filter");
    EstimatorOptions& f = s.estimator;
    r.ReadNumber("w1", f.w1);
    r.ReadNumber("w2", f.w2);
    r.ReadBool("iterated", f.iterated);
    r.ReadInt("iterations", f.iterations);
    r.ReadBool("match_sensors", s.filters_match_sensors);
    r.ReadNumber("pixel_sigma_px", f.pixel_sigma_px);
    r.ReadNumber("accel_psd", f.accel_psd);
    r.ReadNumber("angular_accel_psd", f.angular_accel_psd);
    r.ReadNumber("initial_velocity_sigma_fps", f.initial_velocity_sigma_fps);
    r.ReadNumber("initial_yaw_sigma_deg", f.initial_yaw_sigma_deg);
    r.ReadNumber("initial_pitch_sigma_deg", f.initial_pitch_sigma_deg);
    r.ReadNumber("initial_rate_sigma_dps", f.initial_rate_sigma_dps);
    r.ReadNumber("initial_along_sigma_ft", f.initial_position_sigma_ft(0));
    r.ReadNumber("initial_cross_sigma_ft", f.initial_position_sigma_ft(1));
    r.ReadNumber("initial_height_sigma_ft", f.initial_position_sigma_ft(2));
    r.RejectUnknown();
  }
  if (const toml::table* t = doc["start"].as_table()) {
    TomlOptionReader r(*t, source_name, "start");
    r.ReadNumber("error_along_ft", s.initial_error_ft(0));
    r.ReadNumber("error_cross_ft", s.initial_error_ft(1));
    r.ReadNumber("error_height_ft", s.initial_error_ft(2));
    r.RejectUnknown();
  }
  ValidateScenario(s, source_name);
  return s;
}

Scenario LoadScenario(const std::string& path) {
  return ScenarioFromToml(files::ReadTextFile(path, "landing configuration", files::kMaxConfigBytes,
                                              files::Kind::kConfig),
                          path);
}

}  // namespace deptrack::landing
