// `deptrack geo`: a site file in ENU and runway coordinates, the stereo
// baseline and each camera's toe-in (§4.4); or one point converted.
#include <fmt/core.h>

#include <memory>
#include <vector>

#include "app/checks.hpp"
#include "app/command.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/site/site.hpp"
#include "deptrack/site/site_report.hpp"

namespace deptrack::app {
namespace {

struct GeoOptions {
  std::string site_path;
  std::string origin;
  std::vector<double> lla;
  std::vector<double> enu;
  std::string unit;
  std::string datum;
};

int RunGeo(const GeoOptions& o) {
  site::Site s = site::LoadSite(o.site_path);
  if (!o.origin.empty()) {
    s.origin_point = o.origin;
    if (const std::string problem = s.Validate(); !problem.empty()) throw ConfigError(problem);
  }
  if (o.lla.empty() && o.enu.empty()) {
    fmt::print("{}", site::FormatGeoReport(s));
    return kExitOk;
  }
  const geo::LengthUnit unit = geo::ParseLengthUnit(o.unit, "--unit");
  const geo::HeightDatum datum = geo::ParseHeightDatum(o.datum, "--datum");
  geo::Lla lla;
  if (!o.lla.empty()) {
    if (o.lla.size() != 3) throw InputError("--lla needs LAT,LON,H");
    if (datum == geo::HeightDatum::kMsl && !s.geoid_separation_given) {
      throw ConfigError(o.site_path + ": --datum msl needs [site] geoid_separation_m");
    }
    lla = {o.lla[0], o.lla[1],
           geo::EllipsoidalHeightM({o.lla[2], unit, datum}, s.geoid_separation_m)};
    if (!(std::abs(lla.lat_deg) <= 90 && std::abs(lla.lon_deg) <= 180)) {
      throw InputError("--lla: latitude must be in [-90, 90] and longitude in [-180, 180]");
    }
  } else {
    if (o.enu.size() != 3) throw InputError("--enu needs E,N,U (metres)");
    lla = s.Frame().LlaFromEnu({o.enu[0], o.enu[1], o.enu[2]});
  }
  fmt::print("{}", site::FormatPointConversion(s, lla, unit, datum));
  return kExitOk;
}

const bool kRegistered = RegisterCommand(
    "geo",
    "Survey points in ENU and runway coordinates, baseline and camera toe-in; or convert "
    "one point",
    [](CLI::App& sub) {
      auto o = std::make_shared<GeoOptions>();
      sub.add_option("--site", o->site_path, "Site file (TOML), e.g. config/kokc_17r.toml")
          ->required();
      sub.add_option("--origin", o->origin, "Survey point to use as ENU origin instead of [site]");
      auto* lla = checks::Elements(
          sub.add_option("--lla", o->lla, "Convert LAT,LON,H (degrees; H in --unit/--datum)")
              ->delimiter(',')
              ->expected(3),
          {{"latitude", {-90, 90}, "degrees"},
           {"longitude", {-180, 180}, "degrees"},
           {"height", {-10000, 100000}, "(in --unit)"}});
      auto* enu = checks::Elements(
          sub.add_option("--enu", o->enu, "Convert E,N,U (metres about the origin)")
              ->delimiter(',')
              ->expected(3),
          {{"east", {-1e6, 1e6}, "m"}, {"north", {-1e6, 1e6}, "m"}, {"up", {-10000, 100000}, "m"}});
      auto* unit = sub.add_option("--unit", o->unit, "Height unit of --lla / output: ft or m");
      auto* datum = sub.add_option("--datum", o->datum, "Height datum: ellipsoid or msl");
      lla->excludes(enu);
      for (auto* opt : {lla, enu}) opt->needs(unit)->needs(datum);
      return [o] { return RunGeo(*o); };
    });

}  // namespace
}  // namespace deptrack::app
