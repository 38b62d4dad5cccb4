#pragma once
// Aircraft types and their 3-D body model for rendering simulated video.
// The model is a handful of convex solids (fuselage, two wing panels, two
// tailplane halves, fin, engine nacelles) in the body frame; a camera sees
// the union of their projections, and the projection of a convex solid is
// the convex hull of its projected vertices, so rendering needs no meshes.
//
// Body frame: x forward (along the velocity), y to the left, horizontal
// (wings level: no bank is modelled), z = x × y (up when level). Origin on
// the fuselage axis at half its length: the point the trajectory follows.
// Dimensions from published type data (rounded), enough that the silhouette
// has the right size and aspect at every range.

#include <Eigen/Core>
#include <string>
#include <string_view>
#include <vector>

namespace deptrack::sim {

struct AircraftType {
  std::string name;
  double span_m = 35.8;
  double length_m = 39.5;
  double fuselage_diameter_m = 3.76;
  double tail_height_m = 7.6;  // fin tip above the fuselage axis
  // Wing planform (one panel runs from the axis to the tip).
  double wing_root_chord_m = 7.3;
  double wing_tip_chord_m = 1.25;
  double wing_sweep_deg = 27.0;  // leading edge
  double wing_dihedral_deg = 6.0;
  double wing_root_le_m = 14.0;  // root leading edge behind the nose
  double wing_z_m = -1.2;        // root chord plane below the axis (low wing)
  double wing_thickness = 0.12;  // thickness over chord
  // Tailplane and fin.
  double tailplane_span_m = 14.35;
  double tailplane_root_chord_m = 4.0;
  double tailplane_tip_chord_m = 1.3;
  double tailplane_sweep_deg = 32.0;
  double fin_root_chord_m = 6.0;
  double fin_tip_chord_m = 1.8;
  double fin_sweep_deg = 38.0;
  // Engines: nacelles under (or on) the wing, at these fractions of the
  // semi-span, one per side each.
  std::vector<double> engine_span_fraction = {0.27};
  double nacelle_diameter_m = 2.0;
  double nacelle_length_m = 4.0;
};

// "seneca" (PA-34 light twin), "737" (737-800) or "747" (747-400),
// case-insensitive. Throws ConfigError naming the known types otherwise.
AircraftType AircraftByName(std::string_view name);
std::vector<std::string> KnownAircraftNames();

// One convex solid of the body model: its vertices, body frame, metres.
struct ConvexPart {
  std::string name;  // "fuselage", "left wing", ...
  std::vector<Eigen::Vector3d> vertices_body_m;
};

// The body model of a type: fuselage, wings, tailplane, fin, nacelles.
std::vector<ConvexPart> BodyModel(const AircraftType& type);

// Rotation body → ENU for an aircraft flying along `velocity_enu_mps` with
// its wings level. Below 0.5 m/s (standing still) the nose points along
// `fallback_forward_enu` (projected on the horizontal).
Eigen::Matrix3d EnuFromBody(const Eigen::Vector3d& velocity_enu_mps,
                            const Eigen::Vector3d& fallback_forward_enu = Eigen::Vector3d::UnitY());

}  // namespace deptrack::sim
