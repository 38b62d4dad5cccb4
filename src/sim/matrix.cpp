#include "deptrack/sim/matrix.hpp"

#include <fmt/format.h>

#include <cmath>

#include "deptrack/core/error.hpp"
#include "deptrack/geo/geodesy.hpp"

namespace deptrack::sim {
namespace {

// The looks: light and sensor. Colours are BGR.
RenderOptions Bright() { return RenderOptions{}; }

RenderOptions BrightShaded() {
  RenderOptions r;
  r.aircraft_top_bgr = cv::Vec3b(150, 150, 152);  // sunlit upper fuselage and wings
  r.aircraft_bgr = cv::Vec3b(58, 62, 68);
  return r;
}

// A uniform grey sky with a grey aircraft: half the contrast of Bright.
RenderOptions Overcast() {
  RenderOptions r;
  r.sky_horizon_bgr = cv::Vec3b(200, 200, 198);
  r.sky_high_bgr = cv::Vec3b(186, 184, 181);
  r.ground_bgr = cv::Vec3b(66, 86, 80);
  r.aircraft_bgr = cv::Vec3b(138, 140, 142);
  r.noise_sigma_gray = 2.5;
  return r;
}

// A low sun behind the cameras: a warm sky, a dark ground, and an aircraft
// whose lit upper half is brighter than the sky and whose belly is darker
// (a silhouette of both polarities).
RenderOptions LowSun() {
  RenderOptions r;
  r.sky_horizon_bgr = cv::Vec3b(120, 168, 222);
  r.sky_high_bgr = cv::Vec3b(172, 150, 128);
  r.ground_bgr = cv::Vec3b(38, 58, 58);
  r.aircraft_top_bgr = cv::Vec3b(176, 212, 236);
  r.aircraft_bgr = cv::Vec3b(66, 78, 88);
  return r;
}

DepartureSpec Departure(const char* aircraft, double gradient, RenderOptions look,
                        double turn_deg = 0.0, double turn_height_m = 1e9) {
  DepartureSpec d;
  d.aircraft = aircraft;
  d.climb_gradient = gradient;
  d.turn_deg = turn_deg;
  d.turn_height_m = turn_height_m;
  d.look = std::move(look);
  return d;
}

Installation Install(BoxPlacement placement, double baseline_m, bool straddle, int width,
                     int height, double focal_px, double aim_range_m) {
  Installation i;
  i.placement = placement;
  i.baseline_m = baseline_m;
  i.straddle = straddle;
  i.lateral_m = straddle ? baseline_m / 2 : 90.0;
  i.image_width = width;
  i.image_height = height;
  i.focal_px = focal_px;
  i.aim_range_m = aim_range_m;
  return i;
}

MatrixEntry Entry(std::string name, std::string description, std::optional<Installation> inst,
                  double frame_rate_hz, std::optional<DepartureSpec> departure) {
  MatrixEntry e;
  e.name = std::move(name);
  e.description = std::move(description);
  e.installation = std::move(inst);
  e.scenario.frame_rate_hz = frame_rate_hz;
  e.scenario.custom = std::move(departure);
  e.video.max_range_m = 5000.0;  // the last evaluation band ends at 5 km
  return e;
}

std::vector<MatrixEntry> BuildMatrix() {
  using P = BoxPlacement;
  std::vector<MatrixEntry> m;
  {
    auto e = Entry("kokc", "the shipped KOKC 17R site and its default 737 departure", std::nullopt,
                   15.0, std::nullopt);
    e.video.max_range_m = 8000.0;  // as the demo renders it
    m.push_back(std::move(e));
  }
  m.push_back(Entry("start-hd-737",
                    "HD cameras with a short lens beside the runway start: the 737 rolls past "
                    "between the boxes and climbs away",
                    Install(P::kStart, 120, true, 1920, 1080, 1500, 800), 30.0,
                    Departure("737", 0.07, Bright())));
  m.push_back(Entry("start-720-seneca", "a light twin, steep, small boxes 60 m apart, overcast",
                    Install(P::kStart, 60, true, 1280, 720, 2000, 1200), 25.0,
                    Departure("seneca", 0.10, Overcast())));
  m.push_back(Entry("start-640-747", "a 747 climbing shallowly into a low sun, VGA sensors",
                    Install(P::kStart, 200, true, 640, 480, 1800, 1500), 25.0,
                    Departure("747", 0.04, LowSun())));
  {
    auto e = Entry("start-1080-737-turn", "a 737 turning right at 120 m, shaded, H.264 video",
                   Install(P::kStart, 250, true, 1920, 1080, 3000, 2000), 30.0,
                   Departure("737", 0.09, BrightShaded(), 25.0, 120.0));
    e.video.codec = "h264";
    m.push_back(std::move(e));
  }
  m.push_back(Entry("mid-1080-747-turn", "boxes beside the runway middle; a 747 turning right",
                    Install(P::kMiddle, 200, true, 1920, 1080, 3000, 2000), 25.0,
                    Departure("747", 0.05, LowSun(), 30.0, 150.0)));
  {
    auto look = Bright();
    auto e = Entry("mid-640-seneca",
                   "both boxes on one side of the runway middle; a Seneca at 12 %, heavy JPEG "
                   "compression",
                   Install(P::kMiddle, 90, false, 640, 480, 2500, 1500), 25.0,
                   Departure("seneca", 0.12, look));
    e.video.jpeg_quality = 40;
    m.push_back(std::move(e));
  }
  {
    auto look = Overcast();
    look.row_noise_sigma_gray = 1.5;
    m.push_back(Entry("mid-720-737", "a long lens at the runway middle, overcast, readout banding",
                      Install(P::kMiddle, 150, true, 1280, 720, 6000, 2500), 30.0,
                      Departure("737", 0.06, look)));
  }
  m.push_back(Entry("end-640-737", "a very long lens near the departure end, a 3 % climb",
                    Install(P::kDepartureEnd, 300, true, 640, 480, 9000, 3000), 30.0,
                    Departure("737", 0.03, Bright())));
  {
    auto look = Overcast();
    look.fixed_pattern_sigma_gray = 3.0;
    m.push_back(Entry("end-720-737-turn", "near the departure end; a 737 turning left at 120 m",
                      Install(P::kDepartureEnd, 150, true, 1280, 720, 4500, 2500), 30.0,
                      Departure("737", 0.08, look, -20.0, 120.0)));
  }
  {
    auto look = BrightShaded();
    look.gain_flicker_sigma = 0.02;
    m.push_back(Entry("end-1080-seneca-turn",
                      "both boxes on one side near the departure end; a Seneca turning 40° left, "
                      "auto-exposure flicker",
                      Install(P::kDepartureEnd, 80, false, 1920, 1080, 3500, 1500), 25.0,
                      Departure("seneca", 0.08, look, -40.0, 100.0)));
  }
  m.push_back(Entry("end-720-747", "a 747 at 3.5 % near the departure end, low sun",
                    Install(P::kDepartureEnd, 260, true, 1280, 720, 7000, 3000), 25.0,
                    Departure("747", 0.035, LowSun())));
  {
    auto e = Entry("kokc-hard",
                   "KOKC with every distractor: clouds, an illumination step, birds, camera "
                   "shake, a landing on the parallel runway, a pole",
                   std::nullopt, 15.0, std::nullopt);
    e.scenario.departure = "hard";
    e.video.max_range_m = 8000.0;
    e.distractor = true;
    m.push_back(std::move(e));
  }
  {
    auto d = Departure("737", 0.07, Bright());
    d.distractors = true;
    auto e = Entry("start-hd-hard", "start-hd-737 with every distractor",
                   Install(P::kStart, 120, true, 1920, 1080, 1500, 800), 30.0, d);
    e.distractor = true;
    m.push_back(std::move(e));
  }
  // Runway headings and places vary too, so that nothing depends on a
  // runway along an ENU axis or on one latitude.
  constexpr double kLatitudes[] = {47.0, 35.4, -33.9, 60.3, 1.35, 40.6};
  int k = 0;
  for (auto& e : m) {
    if (!e.installation || e.name == "start-hd-hard") continue;
    e.installation->runway_heading_deg = std::fmod(170.0 + 67.0 * k, 360.0);
    e.installation->origin_lat_deg = kLatitudes[k % 6];
    e.installation->origin_lon_deg = std::fmod(-120.0 + 41.0 * k + 540.0, 360.0) - 180.0;
    ++k;
  }
  return m;
}

}  // namespace

std::string_view ToString(BoxPlacement p) {
  switch (p) {
    case BoxPlacement::kStart:
      return "start";
    case BoxPlacement::kMiddle:
      return "middle";
    case BoxPlacement::kDepartureEnd:
      return "end";
  }
  return "?";
}

std::string Installation::Validate() const {
  auto in = [](double v, double lo, double hi) { return v >= lo && v <= hi; };
  if (!in(origin_lat_deg, -80, 80)) return "origin_lat_deg must be within ±80°";
  if (!in(origin_lon_deg, -180, 180)) return "origin_lon_deg must be within ±180°";
  if (!in(elevation_m, -400, 5000)) return "elevation_m must be in [-400, 5000] m";
  if (!in(runway_heading_deg, 0, 360)) return "runway_heading_deg must be in [0, 360]";
  if (!in(runway_length_m, 500, 5000)) return "runway_length_m must be in [500, 5000] m";
  if (box_along_m >= 0 && box_along_m > runway_length_m + 1000)
    return "box_along_m must be at most 1 km beyond the departure end";
  if (!in(baseline_m, 10, 2000)) return "baseline_m must be in [10, 2000] m";
  if (!in(lateral_m, 5, 2000)) return "lateral_m must be in [5, 2000] m";
  if (straddle && baseline_m / 2 < 30) return "a straddling pair needs baseline_m >= 60 m";
  if (!in(aim_range_m, 100, 20000)) return "aim_range_m must be in [100, 20000] m";
  if (!in(aim_height_factor, 0, 2)) return "aim_height_factor must be in [0, 2]";
  if (!in(mount_height_m, 0, 50)) return "mount_height_m must be in [0, 50] m";
  if (image_width < 16 || image_width > 16384 || image_height < 16 || image_height > 16384)
    return "image_width and image_height must be in 16..16384";
  if (!in(pixel_pitch_um, 0.5, 100)) return "pixel_pitch_um must be in [0.5, 100]";
  if (!in(focal_px, 100, 100000)) return "focal_px must be in [100, 100000]";
  return "";
}

const std::vector<MatrixEntry>& ScenarioMatrix() {
  static const std::vector<MatrixEntry> matrix = BuildMatrix();
  return matrix;
}

const MatrixEntry& MatrixEntryByName(const std::string& name) {
  std::vector<std::string> names;
  for (const auto& e : ScenarioMatrix()) {
    if (e.name == name) return e;
    names.push_back(e.name);
  }
  throw ConfigError(
      fmt::format("--matrix: no scenario '{}' (scenarios: {})", name, fmt::join(names, ", ")));
}

std::string InstallationSiteToml(const std::string& name, const Installation& inst,
                                 const DepartureSpec& departure) {
  if (const auto msg = inst.Validate(); !msg.empty())
    throw ConfigError(fmt::format("installation {}: {}", name, msg));
  const geo::LocalFrame frame(geo::Lla{inst.origin_lat_deg, inst.origin_lon_deg, inst.elevation_m});
  const double h = inst.runway_heading_deg * std::numbers::pi / 180.0;
  const Eigen::Vector3d along(std::sin(h), std::cos(h), 0.0);  // departure direction
  const Eigen::Vector3d right(std::cos(h), -std::sin(h), 0.0);
  double box_along = inst.box_along_m;
  if (box_along < 0) {
    box_along = inst.placement == BoxPlacement::kStart
                    ? 150.0
                    : (inst.placement == BoxPlacement::kMiddle ? inst.runway_length_m / 2
                                                               : inst.runway_length_m - 250.0);
  }
  // Box positions: cross-track offsets (left negative).
  const double left_box = inst.straddle ? -inst.baseline_m / 2 : -inst.lateral_m - inst.baseline_m;
  const double right_box = inst.straddle ? inst.baseline_m / 2 : -inst.lateral_m;
  const Eigen::Vector3d boxes = box_along * along + 0.5 * (left_box + right_box) * right;
  // The aim point: where the nominal departure (turn included), ahead of
  // the boxes, is aim_range_m from their midpoint horizontally, lowered to
  // aim_height_factor of its height (plus the mount height).
  const geo::RunwayFrame runway(frame, frame.LlaFromEnu(Eigen::Vector3d::Zero()),
                                frame.LlaFromEnu(inst.runway_length_m * along));
  const auto path = NominalDeparture(runway, departure);
  Eigen::Vector3d aim = path.back().p_enu_m;
  for (const auto& st : path) {
    const Eigen::Vector3d d = st.p_enu_m - boxes;
    if (d.dot(along) > 0 && std::hypot(d.x(), d.y()) >= inst.aim_range_m) {  // ahead
      aim = st.p_enu_m;
      break;
    }
  }
  aim.z() = inst.aim_height_factor * aim.z() + inst.mount_height_m;
  struct Point {
    const char* name;
    Eigen::Vector3d enu;
  };
  const Point points[] = {
      {"Runway start", Eigen::Vector3d::Zero()},
      {"Departure end", inst.runway_length_m * along},
      {"Master box", box_along * along + right_box * right},
      {"Remote box", box_along * along + left_box * right},
      {"Aim", aim},
      // The ENU origin: on the ground between the boxes, so that ranges
      // from the origin (evaluate --max-range) are ranges from the cameras.
      {"Between the boxes", boxes},
  };
  std::string toml = fmt::format(
      "# Generated by deptrack simulate --matrix {}: a synthetic installation\n"
      "# ({} boxes, {:.0f} m baseline, {}x{} px, f = {:.0f} px).\n"
      "[site]\nname = \"matrix {}\"\norigin = \"Between the boxes\"\n\n",
      name, ToString(inst.placement), inst.baseline_m, inst.image_width, inst.image_height,
      inst.focal_px, name);
  for (const auto& p : points) {
    const auto lla = frame.LlaFromEnu(p.enu);
    toml += fmt::format(
        "[[point]]\nname = \"{}\"\nlat_deg = {:.10f}\nlon_deg = {:.10f}\nheight = {:.4f}\n"
        "height_unit = \"m\"\nheight_datum = \"ellipsoid\"\n\n",
        p.name, lla.lat_deg, lla.lon_deg, lla.h_ellipsoid_m);
  }
  toml +=
      "[runway]\nname = \"matrix\"\nstart = \"Runway start\"\ndeparture_end = \"Departure end\"\n";
  for (const char* cam : {"master", "remote"}) {
    toml += fmt::format(
        "\n[[camera]]\nname = \"{}\"\npoint = \"{}\"\naim_point = \"Aim\"\nmount_height_m = {}\n"
        "image_width = {}\nimage_height = {}\npixel_pitch_um = {}\nfocal_length_mm = {:.6f}\n"
        "pixel_noise_px = 0.5\n",
        cam, std::string(cam) == "master" ? "Master box" : "Remote box", inst.mount_height_m,
        inst.image_width, inst.image_height, inst.pixel_pitch_um,
        inst.focal_px * inst.pixel_pitch_um / 1000.0);
  }
  return toml;
}

std::string DescribeMatrix() {
  std::string out =
      fmt::format("{:<22} {:<7} {:>9} {:>10} {:>7} {:>4} {:<7} {:<14} {}\n", "name", "boxes",
                  "baseline", "sensor", "f_px", "fps", "type", "departure", "description");
  for (const auto& e : ScenarioMatrix()) {
    std::string boxes = "kokc", baseline = "145 m", sensor = "640x480", focal = "8330";
    if (e.installation) {
      const auto& i = *e.installation;
      boxes = std::string(ToString(i.placement)) + (i.straddle ? "" : "/1");
      baseline = fmt::format("{:.0f} m", i.baseline_m);
      sensor = fmt::format("{}x{}", i.image_width, i.image_height);
      focal = fmt::format("{:.0f}", i.focal_px);
    }
    std::string type = "737";  // KOKC's default and hard departures
    std::string dep = e.scenario.departure;
    if (e.scenario.custom) {
      const auto& d = *e.scenario.custom;
      type = d.aircraft;
      dep = fmt::format("{:.1f} %{}", 100 * d.climb_gradient,
                        d.turn_deg != 0 ? fmt::format(" turn {:+.0f}°", d.turn_deg) : "");
    }
    out += fmt::format("{:<22} {:<7} {:>9} {:>10} {:>7} {:>4.0f} {:<7} {:<14} {}\n", e.name, boxes,
                       baseline, sensor, focal, e.scenario.frame_rate_hz, type, dep, e.description);
  }
  return out;
}

}  // namespace deptrack::sim
