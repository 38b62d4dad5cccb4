#include "deptrack/sim/scenario.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <random>

#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"
#include "deptrack/plan/plan.hpp"

namespace deptrack::sim {
namespace {

// The calibration flights of §5.3, shaped so that together they cover the
// image: a light twin (Seneca) flying shallow climbs, offset to either side
// of the centreline and turning both ways. Shallow, because with the
// dissertation's aim (the Waypoint at pixel (320, 440)) the cameras see
// elevations of only ~0.2°–3.4° above the boxes. The validation departure
// is a jet (737-like: long roll, 7 % climb, a left turn at 400 ft).
struct FlightShape {
  const char* name;
  double roll_accel_mps2;
  double rotate_speed_mps;
  double climb_speed_mps;
  double climb_gradient;
  double turn_height_m;
  double turn_deg;
  double lateral_offset_m;
  bool jet;
};
constexpr FlightShape kCalibrationFlights[] = {
    {"calib1", 1.6, 40.0, 45.0, 0.030, 45.0, 20.0, 0.0, false},
    {"calib2", 1.6, 40.0, 45.0, 0.045, 75.0, -20.0, -25.0, false},
    {"calib3", 1.6, 40.0, 45.0, 0.055, 100.0, 15.0, 25.0, false},
};
constexpr FlightShape kDeparture = {"departure", 1.9, 72.0, 80.0, 0.07, 122.0, -15.0, 3.0, true};
// The other validation departures (ScenarioOptions::departure).
constexpr FlightShape kSenecaDeparture = {"departure", 1.6, 40.0, 45.0, 0.05, 1e9, 0.0, 0.0, false};
constexpr FlightShape kTurnDeparture = {"departure", 1.7, 80.0, 85.0, 0.055, 80.0, 35.0, 0.0, true};
constexpr FlightShape kHardDeparture = {"departure", 1.9, 72.0, 80.0, 0.07, 1e9, 0.0, 3.0, true};
constexpr double kParallelRunwayOffsetM = -350.0;  // left of the departure direction

// A landing on the parallel runway: a departure flown backwards in time
// (a 3° approach, touch-down, and a roll that slows down), timed so that it
// is on final while the departure climbs out.
std::vector<StateEnu> ParallelLanding(const geo::RunwayFrame& runway, TimeNs t0,
                                      std::uint64_t seed) {
  DepartureOptions d;
  d.rate_hz = 10.0;
  d.duration_s = 150.0;
  d.roll_accel_mps2 = 2.0;
  d.rotate_speed_mps = 68.0;
  d.climb_speed_mps = 72.0;
  d.climb_gradient = 0.0524;  // tan 3°
  d.lateral_offset_m = kParallelRunwayOffsetM;
  d.seed = seed;
  const auto fwd = SimulateDeparture(runway, d);
  std::vector<StateEnu> out;
  out.reserve(fwd.size());
  const TimeNs end = fwd.back().t;
  for (auto it = fwd.rbegin(); it != fwd.rend(); ++it) {
    StateEnu s = *it;
    s.t = t0 + (end - it->t);
    s.v_enu_mps = -it->v_enu_mps;
    out.push_back(s);
  }
  return out;
}

// The trajectory options of a flight shape (rate, duration, time and seed
// are the caller's).
DepartureOptions ShapeOptions(const FlightShape& shape) {
  DepartureOptions d;
  d.roll_accel_mps2 = shape.roll_accel_mps2;
  d.rotate_speed_mps = shape.rotate_speed_mps;
  d.climb_speed_mps = shape.climb_speed_mps;
  d.climb_gradient = shape.climb_gradient;
  d.turn_height_m = shape.turn_height_m;
  d.turn_deg = shape.turn_deg;
  d.lateral_offset_m = shape.lateral_offset_m;
  return d;
}

// Roll and speeds of a custom departure by type (as the named departures').
FlightShape CustomShape(const DepartureSpec& d) {
  FlightShape f = kDeparture;
  if (d.aircraft == "seneca") f = kSenecaDeparture;
  if (d.aircraft == "747") f = kTurnDeparture;
  f.jet = d.aircraft != "seneca";
  f.climb_gradient = d.climb_gradient;
  f.turn_deg = d.turn_deg;
  f.turn_height_m = d.turn_deg == 0.0 ? 1e9 : d.turn_height_m;
  f.lateral_offset_m = d.lateral_offset_m;
  return f;
}

const FlightShape& DepartureShape(const std::string& kind) {
  if (kind == "seneca") return kSenecaDeparture;
  if (kind == "turn") return kTurnDeparture;
  if (kind == "hard") return kHardDeparture;
  return kDeparture;
}

}  // namespace

std::string ScenarioOptions::Validate() const {
  // Valid ranges (README "Valid ranges"); NaN fails every one of them.
  auto in = [](double v, double lo, double hi) { return v >= lo && v <= hi; };
  if (seed > kMaxSeed) {
    return fmt::format(
        "seed = {} must be in [0, {}] (the per-flight seeds derived from it stay "
        "distinct)",
        seed, kMaxSeed);
  }
  if (!(t0 >= 0 && t0 <= kMaxStartNs)) return "t0 must be between 1970 and 2100";
  if (!in(pixel_sigma_px, 0, 100)) return "pixel_sigma_px must be in [0, 100] pixels";
  if (!in(frame_rate_hz, kMinRateHz, kMaxRateHz)) {
    return fmt::format("frame_rate_hz = {} must be in [{}, {}] Hz", frame_rate_hz, kMinRateHz,
                       kMaxRateHz);
  }
  if (!in(truth_rate_hz, kMinRateHz, kMaxRateHz)) {
    return fmt::format("truth_rate_hz = {} must be in [{}, {}] Hz", truth_rate_hz, kMinRateHz,
                       kMaxRateHz);
  }
  if (!in(clock_offset_s, -kMaxClockOffsetS, kMaxClockOffsetS)) {
    return fmt::format("clock_offset_s = {} must be within ±{} s (a day)", clock_offset_s,
                       kMaxClockOffsetS);
  }
  if (!(outlier_fraction >= 0 && outlier_fraction < 0.5))
    return "outlier_fraction must be in [0, 0.5)";
  if (!in(yaw_error_deg, 0, 10) || !in(pitch_error_deg, 0, 10) || !in(roll_error_deg, 0, 10))
    return "yaw_error_deg, pitch_error_deg and roll_error_deg must be in [0, 10] degrees";
  if (!in(focal_error_frac, 0, 0.5)) return "focal_error_frac must be in [0, 0.5]";
  if (!in(principal_point_error_px, 0, 1000))
    return "principal_point_error_px must be in [0, 1000] pixels";
  if (!(span_m > 0 && span_m <= 100) || !(jet_span_m > 0 && jet_span_m <= 100))
    return "span_m and jet_span_m must be in (0, 100] metres";
  const auto known = KnownDepartures();
  if (std::find(known.begin(), known.end(), departure) == known.end())
    return fmt::format("departure '{}' is not one of {}", departure, fmt::join(known, ", "));
  if (custom) {
    if (const auto msg = custom->Validate(); !msg.empty()) return "departure: " + msg;
  }
  return "";
}

std::string DepartureSpec::Validate() const {
  const auto known = KnownAircraftNames();
  if (std::find(known.begin(), known.end(), aircraft) == known.end())
    return fmt::format("aircraft '{}' is not one of {}", aircraft, fmt::join(known, ", "));
  if (!(climb_gradient >= 0.01 && climb_gradient <= 0.3))
    return fmt::format("climb_gradient = {} must be in [0.01, 0.3]", climb_gradient);
  if (!(std::abs(turn_deg) <= 180)) return "turn_deg must be within ±180 degrees";
  if (!(turn_height_m > 0)) return "turn_height_m must be > 0";
  if (!(std::abs(lateral_offset_m) <= 2000)) return "lateral_offset_m must be within ±2000 m";
  if (const auto msg = look.Validate(); !msg.empty()) return "look: " + msg;
  return "";
}

std::string DepartureVideoOptions::Validate() const {
  if (codec != "mjpg" && codec != "h264")
    return fmt::format("codec '{}' is not mjpg or h264", codec);
  if (jpeg_quality < 1 || jpeg_quality > 100) return "jpeg_quality must be in 1..100";
  if (!(max_seconds >= 0 && max_seconds <= kMaxVideoSeconds)) {
    return fmt::format("max_seconds = {} must be in [0, {}] s (0 = until max_range_m)", max_seconds,
                       kMaxVideoSeconds);
  }
  if (!(max_range_m > 0 && max_range_m <= 50000)) return "max_range_m must be in (0, 50000] m";
  return "";
}

std::vector<StateEnu> NominalDeparture(const geo::RunwayFrame& runway, const DepartureSpec& spec) {
  if (const auto msg = spec.Validate(); !msg.empty()) throw ConfigError("departure: " + msg);
  DepartureOptions d = ShapeOptions(CustomShape(spec));
  d.rate_hz = 10.0;
  d.duration_s = 200.0;
  d.jitter_accel_mps2 = 0.0;
  return SimulateDeparture(runway, d);
}

std::vector<std::string> KnownDepartures() { return {"default", "seneca", "turn", "hard"}; }

Scenario MakeScenario(const site::Site& site, const ScenarioOptions& o) {
  if (const auto msg = o.Validate(); !msg.empty()) throw ConfigError("simulate: " + msg);
  if (site.cameras.empty()) throw ConfigError(site.source + ": no [[camera]] to simulate");
  std::mt19937_64 rng(o.seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  Scenario sc;
  std::vector<camera::Pinhole> cams;
  for (const auto& install : site.cameras) {
    camera::PinholeParams p = plan::MakeNominalCamera(site, install.name).params();
    p.attitude.yaw_deg += o.yaw_error_deg * n01(rng);
    p.attitude.pitch_deg += o.pitch_error_deg * n01(rng);
    p.attitude.roll_deg += o.roll_error_deg * n01(rng);
    p.focal_px *= 1.0 + o.focal_error_frac * n01(rng);
    p.principal_point_px += o.principal_point_error_px * Eigen::Vector2d(n01(rng), n01(rng));
    cams.emplace_back(p);
    camera::CameraCalibration cal;
    cal.name = install.name;
    cal.image = {install.image_width, install.image_height};
    cal.frame_origin = site.Point(site.origin_point).lla;
    cal.preferred = camera::ModelKind::kPinhole;
    cal.pinhole = p;
    cal.dlt = camera::Dlt::FromPinhole(cams.back()).matrix();
    cal.fit.diagnosis = "simulated truth (not fitted)";
    cal.provenance.created_utc = FormatUtc(NowUtc(), TimeBase::kUnixEpoch);
    cal.provenance.tool = "deptrack " DEPTRACK_VERSION " simulate";
    cal.provenance.method = fmt::format("nominal installation + seeded errors (seed {})", o.seed);
    cal.provenance.inputs = {site.source};
    sc.true_cameras.push_back(cal);
  }
  const auto runway = site.Runway();
  const auto frame = site.Frame();
  auto departure_options = [&](const FlightShape& shape, int index) {
    DepartureOptions d = ShapeOptions(shape);
    d.t0 = o.t0 + index * 600 * kNsPerSecond;  // ten minutes apart
    d.duration_s = 170.0;
    d.seed = o.seed * 1000 + static_cast<std::uint64_t>(index);
    return d;
  };
  auto fly = [&](const FlightShape& shape, int index, double span_m) {
    SimulatedFlight f;
    f.name = shape.name;
    const DepartureOptions d = departure_options(shape, index);
    f.states = SimulateDeparture(runway, d);
    f.truth = ToTruthTrack(f.states, frame, o.truth_rate_hz, TimeBase::kUnixEpoch);
    for (size_t c = 0; c < cams.size(); ++c) {
      ObservationOptions obs;
      obs.rate_hz = o.frame_rate_hz;
      // The cameras are not frame-synchronised: each starts at its own phase.
      obs.phase = FromSeconds(0.017 * static_cast<double>(c));
      obs.pixel_sigma_px = o.pixel_sigma_px;
      obs.clock_offset_s = o.clock_offset_s;
      obs.outlier_fraction = o.outlier_fraction;
      obs.span_m = span_m;
      obs.seed = d.seed * 10 + c;
      const auto& install = site.cameras[c];
      f.tracks.push_back(ObserveTrack(cams[c], {install.image_width, install.image_height},
                                      f.states, obs, install.name));
      f.tracks.back().base = TimeBase::kUnixEpoch;
    }
    return f;
  };
  int index = 0;
  // A custom departure's calibration flights climb at gradients scaled to
  // it (0.8, 0.95 and 1.1 times its gradient), so that they cross the part
  // of the image the departure crosses (a long lens sees only a degree or
  // two around the departure path).
  //
  // Where they turn is chosen from what the cameras see: each flight is
  // first flown straight, and it turns at the height it has at 60, 75 and
  // 90 % of the stretch that every camera sees. A narrow lens aimed far out
  // would otherwise lose the flights in their turns before they reach its
  // view, and a wide one would see no turn at all.
  const double calib_scale = o.custom ? o.custom->climb_gradient / 0.05 : 1.0;  // turn heights
  constexpr double kTurnFraction[] = {0.6, 0.75, 0.9};
  constexpr double kGradientFactor[] = {0.8, 0.95, 1.1};
  for (auto shape : kCalibrationFlights) {
    shape.turn_height_m *= calib_scale;
    if (o.custom && o.custom->turn_deg != 0.0) {
      // A turning departure: the cameras are aimed along its turned path,
      // so the flights turn the same way, by 0.8, 1 and 1.2 times its turn,
      // from about its turn height.
      shape.climb_gradient = kGradientFactor[index] * o.custom->climb_gradient;
      constexpr double kTurnFactor[] = {0.8, 1.0, 1.2};
      shape.turn_deg = kTurnFactor[index] * o.custom->turn_deg;
      shape.turn_height_m = o.custom->turn_height_m * (0.9 + 0.1 * index);
    } else if (o.custom) {
      shape.climb_gradient = kGradientFactor[index] * o.custom->climb_gradient;
      FlightShape straight = shape;
      straight.turn_height_m = 1e9;
      double h_first = -1, h_last = -1;
      for (const auto& st : SimulateDeparture(runway, departure_options(straight, index))) {
        bool everywhere = true;
        for (size_t c = 0; c < cams.size() && everywhere; ++c) {
          const auto px = cams[c].Project(st.p_enu_m);
          const auto& install = site.cameras[c];
          everywhere =
              px && camera::ImageSize{install.image_width, install.image_height}.Contains(*px);
        }
        if (!everywhere) continue;
        const double h = runway.FromEnu(st.p_enu_m).height_m;
        if (h_first < 0) h_first = h;
        h_last = h;
      }
      if (h_last > h_first + 1.0) {
        const double f = kTurnFraction[index];
        shape.turn_height_m = std::max(5.0, h_first + f * (h_last - h_first));
      }
    }
    sc.calibration_flights.push_back(fly(shape, index++, o.span_m));
  }
  if (o.custom) {
    sc.departure_aircraft = AircraftByName(o.custom->aircraft);
    sc.departure = fly(CustomShape(*o.custom), index, sc.departure_aircraft.span_m);
  } else {
    sc.departure_aircraft = AircraftByName(o.departure == "default" || o.departure == "hard"
                                               ? "737"
                                               : (o.departure == "seneca" ? "seneca" : "747"));
    // The default departure keeps the span it always had (other results
    // depend on it); the others take their type's.
    const double dep_span_m =
        o.departure == "default"
            ? o.jet_span_m
            : (o.departure == "seneca" ? o.span_m : sc.departure_aircraft.span_m);
    sc.departure = fly(DepartureShape(o.departure), index, dep_span_m);
  }
  const bool distractors = o.custom ? o.custom->distractors : o.departure == "hard";

  for (size_t c = 0; c < cams.size(); ++c) {
    RenderOptions r = o.custom ? o.custom->look : RenderOptions{};
    r.scene_seed = o.seed * 100 + c;
    if (distractors) {
      r.clouds = true;
      r.illumination_step = true;
      r.illumination_step_time_s = 45.0;  // while the aircraft climbs out
      r.bird_count = 4;
      r.shake_sigma_px = 1.5;
      r.second_track = ParallelLanding(runway, sc.departure.states.front().t + FromSeconds(5.0),
                                       o.seed * 1000 + 77);
      r.second_aircraft = AircraftByName("737");
      // A pole in front of the camera where the path is 1.5 km out: a
      // vertical bar 6 px wide from the image bottom to 40 px above it.
      const auto& install = site.cameras[c];
      const camera::ImageSize size{install.image_width, install.image_height};
      for (const auto& st : sc.departure.states) {
        if ((st.p_enu_m - cams[c].Center()).norm() < 1500.0) continue;
        const auto px = cams[c].Project(st.p_enu_m);
        if (px && size.Contains(*px)) {
          const double u = px->x(), top = px->y() - 40.0;
          r.occluder_px = {
              {u - 3, top}, {u + 3, top}, {u + 3, size.height + 1.0}, {u - 3, size.height + 1.0}};
        }
        break;
      }
    }
    sc.departure_render.push_back(std::move(r));
  }
  return sc;
}

std::vector<std::string> WriteScenario(const std::string& dir, const Scenario& sc,
                                       const site::Site& site) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw InputError(dir + ": cannot create directory: " + ec.message());
  std::vector<std::string> written;
  for (const auto& cal : sc.true_cameras) {
    const auto path = fmt::format("{}/true_{}.toml", dir, cal.name);
    camera::SaveCalibration(path, cal);
    written.push_back(path);
  }
  auto write_flight = [&](const SimulatedFlight& f) {
    const auto truth_path = fmt::format("{}/{}_truth.csv", dir, f.name);
    io::WriteTruthCsv(truth_path, f.truth);
    written.push_back(truth_path);
    for (size_t c = 0; c < f.tracks.size(); ++c) {
      const auto path = fmt::format("{}/{}_{}.csv", dir, f.name, site.cameras[c].name);
      io::WriteTrack2dCsv(path, f.tracks[c]);
      written.push_back(path);
    }
  };
  for (const auto& f : sc.calibration_flights) write_flight(f);
  write_flight(sc.departure);
  return written;
}

DepartureVideos WriteDepartureVideos(const std::string& dir, const Scenario& sc,
                                     const site::Site& site, const ScenarioOptions& o,
                                     const DepartureVideoOptions& v) {
  if (const auto msg = o.Validate(); !msg.empty()) throw ConfigError("simulate: " + msg);
  if (const auto msg = v.Validate(); !msg.empty()) throw ConfigError("simulate --video: " + msg);
  if (sc.departure.states.empty()) throw ConfigError("simulate: the departure has no states");
  if (sc.true_cameras.size() != site.cameras.size() ||
      sc.departure_render.size() != site.cameras.size())
    throw ConfigError("simulate: the scenario was made for another site");
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw InputError(dir + ": cannot create directory: " + ec.message());
  const auto& states = sc.departure.states;
  // Midpoint of the cameras: the range limit is measured from there.
  Eigen::Vector3d mid = Eigen::Vector3d::Zero();
  std::vector<camera::Pinhole> cams;
  for (const auto& cal : sc.true_cameras) {
    cams.emplace_back(*cal.pinhole);
    mid += cams.back().Center() / static_cast<double>(sc.true_cameras.size());
  }
  // Until the aircraft is max_range_m away, once it has been nearer.
  TimeNs end = states.back().t;
  bool near = false;
  for (const auto& s : states) {
    const double r = (s.p_enu_m - mid).norm();
    near = near || r < v.max_range_m;
    if (near && r > v.max_range_m) {
      end = s.t;
      break;
    }
  }
  DepartureVideos out;
  const std::string ext = v.codec == "h264" ? "mp4" : "avi";
  for (size_t c = 0; c < cams.size(); ++c) {
    const auto& install = site.cameras[c];
    VideoOptions vo;
    vo.frame_rate_hz = o.frame_rate_hz;
    // Each camera at its own phase, as the simulated 2-D tracks.
    vo.first_frame_t = states.front().t + FromSeconds(0.017 * static_cast<double>(c));
    vo.duration_s = ToSeconds(end - vo.first_frame_t);
    if (v.max_seconds > 0) vo.duration_s = std::min(vo.duration_s, v.max_seconds);
    vo.clock_offset_s = o.clock_offset_s;
    vo.codec = v.codec;
    vo.jpeg_quality = v.jpeg_quality;
    vo.render = sc.departure_render[c];
    vo.seed = o.seed * 31 + c;
    const auto path = fmt::format("{}/departure_{}.{}", dir, install.name, ext);
    out.videos.push_back(RenderVideo(cams[c], {install.image_width, install.image_height}, states,
                                     sc.departure_aircraft, vo, path));
    out.written.push_back(out.videos.back().video_path);
    out.written.push_back(out.videos.back().stamps_path);
  }
  // The truth at the first camera's frame times (GPS time, not stamps).
  out.truth_path = dir + "/departure_truth_video.csv";
  files::AtomicFile truth_file(out.truth_path);
  std::ostream& f = truth_file.out();
  f << "utc,lat_deg,lon_deg,h_ellipsoid_m,e_m,n_m,u_m\n";
  const auto frame = site.Frame();
  const TimeNs offset = FromSeconds(o.clock_offset_s);
  for (const auto& stamp : out.videos.front().frames) {
    const TimeNs t = stamp.utc + offset;
    const Eigen::Vector3d p = InterpolateState(states, t).p_enu_m;
    const auto lla = frame.LlaFromEnu(p);
    f << fmt::format("{},{:.10f},{:.10f},{:.4f},{:.4f},{:.4f},{:.4f}\n",
                     FormatUtc(t, TimeBase::kUnixEpoch), lla.lat_deg, lla.lon_deg,
                     lla.h_ellipsoid_m, p.x(), p.y(), p.z());
  }
  truth_file.Commit();
  out.written.push_back(out.truth_path);
  return out;
}

}  // namespace deptrack::sim
