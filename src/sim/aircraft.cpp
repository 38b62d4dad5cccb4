#include "deptrack/sim/aircraft.hpp"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cctype>
#include <cmath>
#include <numbers>

#include "core/numeric.hpp"
#include "deptrack/core/error.hpp"

namespace deptrack::sim {
namespace {

AircraftType Seneca() {
  AircraftType a;
  a.name = "seneca";
  a.span_m = 11.86;
  a.length_m = 8.72;
  a.fuselage_diameter_m = 1.30;
  a.tail_height_m = 2.2;
  a.wing_root_chord_m = 1.85;
  a.wing_tip_chord_m = 1.30;
  a.wing_sweep_deg = 2.0;
  a.wing_dihedral_deg = 7.0;
  a.wing_root_le_m = 2.6;
  a.wing_z_m = -0.45;
  a.wing_thickness = 0.15;
  a.tailplane_span_m = 4.1;
  a.tailplane_root_chord_m = 0.95;
  a.tailplane_tip_chord_m = 0.95;
  a.tailplane_sweep_deg = 0.0;
  a.fin_root_chord_m = 1.7;
  a.fin_tip_chord_m = 0.8;
  a.fin_sweep_deg = 40.0;
  a.engine_span_fraction = {0.29};
  a.nacelle_diameter_m = 0.75;
  a.nacelle_length_m = 2.6;
  return a;
}

AircraftType B737() {
  AircraftType a;  // the defaults are a 737-800
  a.name = "737";
  return a;
}

AircraftType B747() {
  AircraftType a;
  a.name = "747";
  a.span_m = 64.4;
  a.length_m = 70.7;
  a.fuselage_diameter_m = 6.5;
  a.tail_height_m = 13.0;
  a.wing_root_chord_m = 14.8;
  a.wing_tip_chord_m = 4.0;
  a.wing_sweep_deg = 40.0;
  a.wing_dihedral_deg = 7.0;
  a.wing_root_le_m = 25.0;
  a.wing_z_m = -2.0;
  a.wing_thickness = 0.11;
  a.tailplane_span_m = 22.2;
  a.tailplane_root_chord_m = 7.5;
  a.tailplane_tip_chord_m = 2.5;
  a.tailplane_sweep_deg = 37.0;
  a.fin_root_chord_m = 11.0;
  a.fin_tip_chord_m = 3.5;
  a.fin_sweep_deg = 45.0;
  a.engine_span_fraction = {0.37, 0.65};
  a.nacelle_diameter_m = 2.7;
  a.nacelle_length_m = 5.5;
  return a;
}

// Body-frame x of a station `from_nose_m` behind the nose.
double BodyX(const AircraftType& a, double from_nose_m) { return 0.5 * a.length_m - from_nose_m; }

// A tapered panel (wing, tailplane half, fin) as a prism: the root and tip
// chords, each with its thickness, laid out from `root_le` (body frame) to
// the tip leading edge `tip_le`; the chord runs aft (−x) and the thickness
// along `thickness_dir`.
ConvexPart Panel(std::string name, const Eigen::Vector3d& root_le, const Eigen::Vector3d& tip_le,
                 double root_chord_m, double tip_chord_m, double thickness_ratio,
                 const Eigen::Vector3d& thickness_dir) {
  ConvexPart p;
  p.name = std::move(name);
  const Eigen::Vector3d aft(-1.0, 0.0, 0.0);
  for (const auto& [le, chord] :
       {std::pair{root_le, root_chord_m}, std::pair{tip_le, tip_chord_m}}) {
    const Eigen::Vector3d half_t = 0.5 * thickness_ratio * chord * thickness_dir;
    for (const double s : {1.0, -1.0}) {
      p.vertices_body_m.push_back(le + s * half_t);
      p.vertices_body_m.push_back(le + chord * aft + s * half_t);
    }
  }
  return p;
}

// A solid of revolution about a line parallel to x: rings of the given radii
// at the given stations (body x), `sides` points each.
ConvexPart Revolution(std::string name, double y, double z, const std::vector<double>& xs,
                      const std::vector<double>& radii, int sides) {
  ConvexPart p;
  p.name = std::move(name);
  for (size_t i = 0; i < xs.size(); ++i) {
    for (int k = 0; k < sides; ++k) {
      const double phi = 2.0 * std::numbers::pi * k / sides;
      p.vertices_body_m.emplace_back(xs[i], y + radii[i] * std::cos(phi),
                                     z + radii[i] * std::sin(phi));
    }
  }
  return p;
}

}  // namespace

std::vector<std::string> KnownAircraftNames() { return {"seneca", "737", "747"}; }

AircraftType AircraftByName(std::string_view name) {
  std::string lower(name);
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (lower == "seneca") return Seneca();
  if (lower == "737") return B737();
  if (lower == "747") return B747();
  throw ConfigError(fmt::format("unknown aircraft type '{}' (known: {})", name,
                                fmt::join(KnownAircraftNames(), ", ")));
}

std::vector<ConvexPart> BodyModel(const AircraftType& a) {
  std::vector<ConvexPart> parts;
  const double L = a.length_m, R = 0.5 * a.fuselage_diameter_m;
  // Fuselage: a radius profile that is concave along the length (blunt nose,
  // parallel section, tapering tail cone), so the solid is convex.
  parts.push_back(Revolution("fuselage", 0.0, 0.0,
                             {BodyX(a, 0.0), BodyX(a, 0.04 * L), BodyX(a, 0.10 * L),
                              BodyX(a, 0.72 * L), BodyX(a, 0.94 * L), BodyX(a, L)},
                             {0.2 * R, 0.75 * R, R, R, 0.5 * R, 0.2 * R}, 12));
  // Wings: low, swept, with dihedral; one convex panel per side.
  const double semi = 0.5 * a.span_m;
  const double sweep = std::tan(a.wing_sweep_deg * kRadPerDeg);
  const double dihedral = std::tan(a.wing_dihedral_deg * kRadPerDeg);
  const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  for (const double side : {1.0, -1.0}) {
    const Eigen::Vector3d root(BodyX(a, a.wing_root_le_m), 0.0, a.wing_z_m);
    const Eigen::Vector3d tip(BodyX(a, a.wing_root_le_m + semi * sweep), side * semi,
                              a.wing_z_m + semi * dihedral);
    parts.push_back(Panel(side > 0 ? "left wing" : "right wing", root, tip, a.wing_root_chord_m,
                          a.wing_tip_chord_m, a.wing_thickness, up));
    // Nacelles hang below the wing, their intake ahead of the leading edge.
    for (const double f : a.engine_span_fraction) {
      const double y = side * f * semi;
      const double le_from_nose = a.wing_root_le_m + f * semi * sweep;
      const double z = a.wing_z_m + f * semi * dihedral - 0.45 * a.nacelle_diameter_m;
      const double front = le_from_nose - 0.55 * a.nacelle_length_m;
      const double rn = 0.5 * a.nacelle_diameter_m;
      parts.push_back(Revolution("nacelle", y, z,
                                 {BodyX(a, front), BodyX(a, front + a.nacelle_length_m)},
                                 {rn, 0.8 * rn}, 10));
    }
  }
  // Tailplane halves at the axis, their root trailing edge near the tail.
  const double tp_semi = 0.5 * a.tailplane_span_m;
  const double tp_sweep = std::tan(a.tailplane_sweep_deg * kRadPerDeg);
  // Root leading edge placed so neither chord reaches past the tail.
  const double tp_root_le = std::min(0.97 * L - a.tailplane_root_chord_m,
                                     L - a.tailplane_tip_chord_m - tp_semi * tp_sweep);
  for (const double side : {1.0, -1.0}) {
    parts.push_back(Panel(side > 0 ? "left tailplane" : "right tailplane",
                          {BodyX(a, tp_root_le), 0.0, 0.2 * R},
                          {BodyX(a, tp_root_le + tp_semi * tp_sweep), side * tp_semi, 0.2 * R},
                          a.tailplane_root_chord_m, a.tailplane_tip_chord_m, 0.10, up));
  }
  // Fin from the axis to tail_height_m above it.
  const double fin_sweep = std::tan(a.fin_sweep_deg * kRadPerDeg);
  const double fin_root_le =
      std::min(0.99 * L - a.fin_root_chord_m, L - a.fin_tip_chord_m - a.tail_height_m * fin_sweep);
  parts.push_back(Panel("fin", {BodyX(a, fin_root_le), 0.0, 0.0},
                        {BodyX(a, fin_root_le + a.tail_height_m * fin_sweep), 0.0, a.tail_height_m},
                        a.fin_root_chord_m, a.fin_tip_chord_m, 0.10, Eigen::Vector3d::UnitY()));
  return parts;
}

Eigen::Matrix3d EnuFromBody(const Eigen::Vector3d& velocity_enu_mps,
                            const Eigen::Vector3d& fallback_forward_enu) {
  const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  Eigen::Vector3d x = velocity_enu_mps;
  if (x.norm() < 0.5 || x.cross(up).norm() < 1e-6 * x.norm()) {
    x = Eigen::Vector3d(fallback_forward_enu.x(), fallback_forward_enu.y(), 0.0);
    if (x.norm() < 1e-9) x = Eigen::Vector3d::UnitY();
  }
  x.normalize();
  const Eigen::Vector3d y = up.cross(x).normalized();  // left, horizontal: wings level
  const Eigen::Vector3d z = x.cross(y);
  Eigen::Matrix3d r;
  r.col(0) = x;
  r.col(1) = y;
  r.col(2) = z;
  return r;
}

}  // namespace deptrack::sim
