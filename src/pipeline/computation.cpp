#include "deptrack/pipeline/computation.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <sstream>

#include "core/toml_reader.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"
#include "deptrack/fusion/centroid.hpp"
#include "deptrack/sim/aircraft.hpp"
#include "deptrack/track/start_region.hpp"
#include "deptrack/triangulate/systematic.hpp"

namespace deptrack::pipeline {
namespace {

const EnumNames<video::Plane> kPlaneNames = {{"green", video::Plane::kGreen},
                                             {"red", video::Plane::kRed},
                                             {"blue", video::Plane::kBlue},
                                             {"gray", video::Plane::kGray}};
const EnumNames<fusion::MotionModel> kModelNames = {
    {"cv", fusion::MotionModel::kConstantVelocity},
    {"ca", fusion::MotionModel::kConstantAcceleration}};
const EnumNames<triangulate::Method> kMethodNames = {{"optimal", triangulate::Method::kOptimal},
                                                     {"linear", triangulate::Method::kLinear},
                                                     {"midpoint", triangulate::Method::kMidpoint}};

// What a known type's centroid model leaves of the offset of the silhouette
// centroid from the reference point (the real aircraft's shape, its bank
// and the tracker's silhouette differ from the body model): fractions of
// the type's size.
constexpr double kModelResidualAlong = 0.015;
constexpr double kModelResidualAcross = 0.005;

double SizeOf(const sim::AircraftType& t) { return std::max(t.length_m, t.span_m); }

}  // namespace

const std::vector<std::string>& ComputationTables() {
  static const std::vector<std::string> kTables = {
      "pipeline", "tracker", "association", "fusion", "triangulation", "departure", "sigma"};
  return kTables;
}

namespace {

// Reads the computation's tables of `doc` over c's values; `effective`
// gets every table's values in effect.
void ReadInto(const toml::table& doc, const std::string& file, Computation& c,
              toml::table& effective) {
  const toml::table empty;
  const auto table = [&](std::string_view name) -> const toml::table& {
    const toml::table* t = SubTable(doc, name, file);
    return t ? *t : empty;
  };
  // One table: its keys read (and echoed), then the rest refused.
  const auto section = [&](std::string_view name, auto&& read) {
    TomlOptionReader r(table(name), file, std::string(name));
    toml::table e;
    r.EchoTo(&e);
    read(r);
    r.RejectUnknown();
    effective.insert_or_assign(name, std::move(e));
  };

  section("pipeline", [&](TomlOptionReader& r) {
    int queue = static_cast<int>(c.frame_queue_capacity);
    int wait_ms = static_cast<int>(c.max_merge_wait.count());
    r.Enum("plane", c.plane, kPlaneNames);
    r.Bool("runway_start_region", c.runway_start_region);
    r.Number("pixel_sigma_px", c.pixel_sigma_px);
    r.Int("frame_queue_capacity", queue);
    r.Int("max_merge_wait_ms", wait_ms);
    if (!(c.pixel_sigma_px > 0 && c.pixel_sigma_px <= 100))
      r.FailAt("pixel_sigma_px", "key 'pixel_sigma_px' must be in (0, 100]");
    if (queue < 1 || queue > 4096)
      r.FailAt("frame_queue_capacity", "key 'frame_queue_capacity' must be in [1, 4096]");
    if (wait_ms < 1 || wait_ms > 10000)
      r.FailAt("max_merge_wait_ms",
               "key 'max_merge_wait_ms' must be in [1, 10000] (live cameras must not be waited for "
               "without end)");
    c.frame_queue_capacity = static_cast<std::size_t>(queue);
    c.max_merge_wait = std::chrono::milliseconds(wait_ms);
  });
  {
    toml::table e;
    c.tracker = track::TrackerOptionsFromToml(table("tracker"), file, &e, c.tracker);
    effective.insert_or_assign("tracker", std::move(e));
  }
  section("association", [&](TomlOptionReader& r) {
    auto& a = c.association;
    r.Int("min_consistent", a.min_consistent);
    r.Int("window", a.window);
    r.Number("max_pair_dt_s", a.max_pair_dt_s);
    r.Number("max_normalised_residual", a.max_normalised_residual);
    r.Number("max_speed_mps", a.max_speed_mps);
    r.Number("min_speed_mps", a.min_speed_mps);
    r.Number("max_descent_mps", a.max_descent_mps);
    r.Number("min_aircraft_size_m", a.min_aircraft_size_m);
    r.Number("min_motion_span_s", a.min_motion_span_s);
    r.Number("forget_s", a.forget_s);
    r.Number("max_part_distance_m", a.max_part_distance_m);
    r.Number("min_whole_area_ratio", a.min_whole_area_ratio);
    r.Number("history_s", a.history_s);
    r.Check(a.Validate());
  });
  section("fusion", [&](TomlOptionReader& r) {
    auto& f = c.fusion;
    r.Enum("model", f.model, kModelNames);
    r.Number("accel_psd", f.accel_psd);
    r.Number("jerk_psd", f.jerk_psd);
    r.Number("gate_chi2", f.gate_chi2);
    r.Int("update_iterations", f.update_iterations);
    r.Int("max_consecutive_gated", f.max_consecutive_gated);
    r.Number("max_coast_s", f.max_coast_s);
    r.Number("init_max_dt_s", f.init_max_dt_s);
    r.Number("init_velocity_sigma_mps", f.init_velocity_sigma_mps);
    r.Number("init_accel_sigma_mps2", f.init_accel_sigma_mps2);
    r.Number("init_min_angle_deg", f.init_min_angle_deg);
    r.Int("restart_confirm_hits", f.restart_confirm_hits);
    r.Number("restart_window_s", f.restart_window_s);
    r.Check(f.Validate());
  });
  section("triangulation", [&](TomlOptionReader& r) {
    auto& t = c.triangulation;
    r.Enum("method", t.method, kMethodNames);
    r.Bool("apply_clock_offsets", t.apply_clock_offsets);
    r.Number("max_origin_mismatch_m", t.max_origin_mismatch_m);
    if (!(t.max_origin_mismatch_m > 0 && t.max_origin_mismatch_m <= 1000))
      r.FailAt("max_origin_mismatch_m", "key 'max_origin_mismatch_m' must be in (0, 1000] m");
  });
  section("departure", [&](TomlOptionReader& r) {
    auto& d = c.departure;
    r.Number("end_after_s", d.end_after_s);
    r.Number("max_length_s", d.max_length_s);
    r.Number("preroll_s", d.preroll_s);
    r.Number("tick_s", d.tick_s);
    r.Check(d.Validate(), "departure.");
  });
  section("sigma", [&](TomlOptionReader& r) {
    r.String("aircraft_type", c.sigma.aircraft_type);
    r.Bool("systematic", c.sigma.systematic);
    if (c.sigma.aircraft_type != "unknown") {
      const auto known = sim::KnownAircraftNames();
      if (std::find(known.begin(), known.end(), c.sigma.aircraft_type) == known.end())
        r.FailAt("aircraft_type",
                 fmt::format("key 'aircraft_type' = \"{}\" is not \"unknown\" or a known type ({})",
                             c.sigma.aircraft_type, fmt::join(known, ", ")));
    }
  });
}

}  // namespace

Computation ReadComputation(const toml::table& doc, const std::string& file, toml::table* echo) {
  Computation c;
  toml::table effective;
  ReadInto(doc, file, c, effective);
  if (echo != nullptr)
    for (auto&& [key, node] : effective) echo->insert_or_assign(key, node);
  return c;
}

std::string ComputationToml(const Computation& c) {
  Computation copy = c;
  toml::table effective;
  ReadInto(toml::table{}, "the computation", copy, effective);
  std::ostringstream out;
  out << "# What deptrack computed (deptrack replay --config reads it back).\n"
      << toml::toml_formatter(effective) << "\n";
  return out.str();
}

Computation LoadComputation(const std::string& path, const toml::table& overrides,
                            const std::vector<std::string>& other_tables) {
  toml::table doc;
  const std::string name = path.empty() ? std::string("the defaults") : path;
  if (!path.empty()) {
    const std::string text =
        files::ReadTextFile(path, "configuration", files::kMaxConfigBytes, files::Kind::kConfig);
    doc = ParseTomlConfig(text, path);
  }
  const auto& mine = ComputationTables();
  for (auto&& [key, node] : doc) {
    if (std::find(other_tables.begin(), other_tables.end(), key.str()) != other_tables.end() ||
        std::find(mine.begin(), mine.end(), key.str()) != mine.end())
      continue;
    throw ConfigError(fmt::format("{}: unknown table '{}' (the computation's tables: [{}])",
                                  Where(path, key.source()), key.str(), fmt::join(mine, "], [")));
  }
  for (auto&& [key, node] : overrides) {
    const toml::table* from = node.as_table();
    if (from == nullptr) continue;
    toml::table* into = doc.get_as<toml::table>(key);
    if (into == nullptr) {
      if (doc.contains(key)) continue;  // not a table: ReadComputation says so
      into = doc.insert_or_assign(key, toml::table{}).first->second.as_table();
    }
    for (auto&& [k, v] : *from) into->insert_or_assign(k, v);
  }
  return ReadComputation(doc, name);
}

triangulate::JobOptions RawTriangulationOptions(const Computation& c) {
  triangulate::JobOptions t = c.triangulation;
  t.pixel_sigma_px = c.pixel_sigma_px;
  t.systematic_uncertainty = c.sigma.systematic;
  t.centroid_offset = c.sigma.aircraft_type == "unknown"
                          ? triangulate::UnknownTypeCentroidOffset()
                          : triangulate::KnownTypeCentroidOffset(
                                SizeOf(sim::AircraftByName(c.sigma.aircraft_type)));
  return t;
}

PipelineSetup SetUpPipeline(const Computation& c,
                            const std::vector<camera::CameraCalibration>& calibrations,
                            const site::Site& site,
                            std::vector<std::unique_ptr<video::FrameSource>> sources, Flow flow) {
  if (sources.size() != calibrations.size())
    throw ConfigError(fmt::format("pipeline: {} sources for {} calibrations", sources.size(),
                                  calibrations.size()));
  PipelineSetup s;
  PipelineOptions& o = s.options;
  o.frame_queue_capacity = c.frame_queue_capacity;
  o.pixel_sigma_px = c.pixel_sigma_px;
  o.fusion = c.fusion;
  o.association = c.association;
  o.departure = c.departure;
  if (flow == Flow::kLive) {
    o.frame_policy = OverflowPolicy::kDropOldest;
    o.max_merge_wait = c.max_merge_wait;
    o.live = true;
    o.keep_run_history = false;
  } else {
    o.frame_policy = OverflowPolicy::kBlock;
    o.max_merge_wait = std::chrono::milliseconds(0);
    o.live = false;
    o.keep_run_history = true;
  }
  // A known type: the fused states are moved onto the reference point by
  // the type's centroid model, and only the model's residual is bounded.
  triangulate::CentroidOffset fused_offset = RawTriangulationOptions(c).centroid_offset;
  if (c.sigma.aircraft_type != "unknown") {
    const sim::AircraftType type = sim::AircraftByName(c.sigma.aircraft_type);
    o.fusion.centroid_model = std::make_shared<const fusion::CentroidModel>(type);
    fused_offset = {kModelResidualAlong, kModelResidualAcross, SizeOf(type)};
  }
  if (c.sigma.systematic) {
    o.fusion.systematic =
        std::make_shared<const triangulate::SystematicModel>(calibrations, fused_offset);
    for (int i = 0; i < o.fusion.systematic->size(); ++i)
      if (!o.fusion.systematic->FullCovariance(i))
        s.warnings.push_back(
            fmt::format("calibration '{}' has no [covariance] table: its [sigma] diagonal is used "
                        "(correlations ignored)",
                        o.fusion.systematic->name(i)));
  }
  for (std::size_t i = 0; i < calibrations.size(); ++i) {
    const auto& cal = calibrations[i];
    CameraStream st;
    st.name = cal.name;
    s.models.push_back(cal.MakeCamera());
    st.camera = s.models.back().get();
    st.clock_offset_s = c.triangulation.apply_clock_offsets ? cal.fit.clock_offset_s : 0.0;
    st.tracker = c.tracker;
    if (c.runway_start_region) {
      bool applied = false;
      st.tracker =
          track::WithRunwayStartRegion(c.tracker, *st.camera, cal.image, site.Runway(), &applied);
      if (!applied)
        s.warnings.push_back(fmt::format(
            "camera '{}' does not see the runway corridor; its track search starts in the "
            "configured region",
            cal.name));
    }
    st.source = std::move(sources[i]);
    s.streams.push_back(std::move(st));
  }
  return s;
}

}  // namespace deptrack::pipeline
