#pragma once
// Where the silhouette centroid of a known aircraft type lies in a camera's
// image relative to the aircraft's reference point (the point its
// trajectory follows: on the fuselage axis at half the fuselage length,
// sim/aircraft.hpp), from the type's body model seen from the camera.
//
// The body model (convex parts, wings level, nose along the velocity) is
// projected through the camera; each part's image is the convex hull of its
// projected vertices; the area-weighted centroid of the union of the hulls
// is computed on 256 scan lines over the silhouette's height (exact spans in
// u). The offset is that centroid minus the projection of the reference
// point, pixels. The fusion filter adds it to each predicted pixel so that
// its state is the reference point, not the centroid.
//
// Immutable after construction; const methods are safe from several threads.

#include <Eigen/Core>
#include <optional>
#include <vector>

#include "deptrack/camera/camera.hpp"
#include "deptrack/sim/aircraft.hpp"

namespace deptrack::fusion {

class CentroidModel {
 public:
  explicit CentroidModel(const sim::AircraftType& type);
  // Centroid minus Project(p), pixels; nullopt when a vertex is behind the
  // camera or the silhouette is degenerate.
  std::optional<Eigen::Vector2d> OffsetPx(const camera::Camera& camera,
                                          const Eigen::Vector3d& p_enu_m,
                                          const Eigen::Vector3d& v_enu_mps) const;
  const sim::AircraftType& type() const { return type_; }

 private:
  sim::AircraftType type_;
  std::vector<sim::ConvexPart> parts_;
};

}  // namespace deptrack::fusion
