#pragma once
// Triangulating paired instants, and the 3-D point CSV.
//
// Point CSV (one row per paired instant, monocular instants included), header
//   utc,e_m,n_m,u_m,lat_deg,lon_deg,h_ellipsoid_m,along_m,cross_m,
//   height_above_runway_m,sigma_e_m,sigma_n_m,sigma_u_m,cameras,method,
//   intersection_angle_deg,reproj_rms_px,status
// Columns:
//   utc                    UTC stamp of the instant: ISO 8601 with date
//                          ("2013-07-26T11:29:13.200000000Z") or, for inputs
//                          without a date, time of day ("11:29:13.200000000").
//   e_m, n_m, u_m          point in the local East-North-Up frame about the
//                          site's origin, metres.
//   lat_deg, lon_deg       WGS-84 geodetic latitude and longitude, degrees.
//   h_ellipsoid_m          height above the WGS-84 ellipsoid, metres (not
//                          MSL: subtract the geoid separation N for MSL).
//   along_m                runway frame: distance along the departure
//                          direction from the departure end of the runway
//                          (DER), metres, negative over the runway.
//   cross_m                horizontal offset from the extended centreline,
//                          metres, positive right of the departure direction.
//   height_above_runway_m  ellipsoidal height above the DER's ellipsoidal
//                          height, metres.
//   sigma_e_m, sigma_n_m, sigma_u_m
//                          one-sigma uncertainty of E, N, U, metres: sqrt of
//                          the diagonal of (Σ JᵀJ/σ²)⁻¹ at the point (the
//                          pixel noise's Cramér-Rao figure; for the linear
//                          and midpoint methods a lower bound) plus, unless
//                          the job turns it off, the errors all frames share
//                          (calibrations, clock offsets, centroid offset;
//                          systematic.hpp).
//   cameras                cameras whose pixels were used, joined by '+'
//                          ("master+remote"); an interpolated pixel is marked
//                          with a trailing '~' ("master+remote~").
//   method                 optimal, linear or midpoint (empty when monocular).
//   intersection_angle_deg largest angle between two cameras' lines of sight
//                          to the point, degrees (small = poor depth).
//   reproj_rms_px          sqrt of the mean over cameras of the squared
//                          reprojection residual, pixels.
//   status                 ok; small_angle (point valid but poorly
//                          conditioned); inconsistent (the cameras disagree
//                          beyond their noise: likely a gross centroid
//                          error; do not use); not_converged, behind_camera,
//                          degenerate (do not use the point); monocular (one
//                          camera only: all numeric fields empty).
// Numeric fields of behind_camera and degenerate rows are empty too. Numbers
// are written with enough digits to round-trip millimetres (positions),
// 1e-9 degrees (lat/lon) and 1e-4 pixels.
//
// Pure functions; thread-compatible value types.

#include <optional>
#include <string>
#include <vector>

#include "deptrack/camera/camera.hpp"
#include "deptrack/geo/geodesy.hpp"
#include "deptrack/triangulate/pairing.hpp"
#include "deptrack/triangulate/triangulate.hpp"

namespace deptrack::triangulate {

// One output row.
struct PointRow {
  TimeNs t = 0;
  std::vector<std::string> cameras;  // names used, '~' suffix when interpolated
  Method method = Method::kOptimal;
  std::optional<Estimate> estimate;  // nullopt: monocular (fewer than two cameras)
  // "monocular" or ToString(estimate->status).
  std::string status() const;
};

// Triangulates each instant with at least two present cameras. cameras[i]
// belongs to paired.cameras[i]; a view's σ is the sample's measured sigma_px
// (pixel_sigma_px when it is 0, unknown) × its sigma_scale.
std::vector<PointRow> TriangulateInstants(const PairedTracks& paired,
                                          const std::vector<const camera::Camera*>& cameras,
                                          Method method, double pixel_sigma_px,
                                          const Options& opts = {});

// The exact header line above (without newline).
std::string PointsCsvHeader();
// Header and rows, each line ending in '\n'.
std::string PointsCsv(const std::vector<PointRow>& rows, TimeBase base,
                      const geo::LocalFrame& frame, const geo::RunwayFrame& runway);
// Throws InputError when the file cannot be written.
void WritePointsCsv(const std::string& path, const std::vector<PointRow>& rows, TimeBase base,
                    const geo::LocalFrame& frame, const geo::RunwayFrame& runway);

struct PointsSummary {
  int rows = 0;
  int points = 0;     // rows with a 3-D point whose status is ok or small_angle
  int monocular = 0;  // rows with one camera
  int failed = 0;     // behind_camera, degenerate or not_converged
  int small_angle = 0;
  int inconsistent = 0;  // views disagree beyond their noise (likely a gross error)
  // Medians over the points, metres and pixels (0 when there are none).
  double median_sigma_e_m = 0, median_sigma_n_m = 0, median_sigma_u_m = 0;
  double median_reproj_rms_px = 0;
};
PointsSummary Summarise(const std::vector<PointRow>& rows);

}  // namespace deptrack::triangulate
