#pragma once
// The fused-track CSV: one row per filtered (or smoothed) state, header
//   utc,e_m,n_m,u_m,lat_deg,lon_deg,h_ellipsoid_m,along_m,cross_m,
//   height_above_runway_m,sigma_e_m,sigma_n_m,sigma_u_m,ve_mps,vn_mps,vu_mps,
//   segment,cameras,status,size_m,cov_en_m2,cov_eu_m2,cov_nu_m2,
//   sigma_ve_mps,sigma_vn_mps,sigma_vu_mps
// The position columns are those of the triangulated points CSV
// (triangulate/output.hpp): ENU about the site origin, WGS-84 latitude,
// longitude and ellipsoidal height, and the runway frame (along from the
// DER, cross right of the departure direction, height above the DER).
//   sigma_e_m, sigma_n_m, sigma_u_m  one-sigma of E, N, U from the filter's
//                                    (or smoother's) covariance, metres
//   ve_mps, vn_mps, vu_mps           velocity, ENU, m/s
//   segment                          0, 1, ...: a new one after every filter reset
//   cameras                          cameras whose centroids were merged into
//                                    the state, '+'-joined ("master+remote")
//   status                           "filtered" or "smoothed"
//   cov_en_m2, cov_eu_m2, cov_nu_m2  the position covariance's off-diagonal terms
//   sigma_ve_mps ... sigma_vu_mps    one-sigma of the velocity, m/s
// analysis::ReadPointsCsv finds the columns it needs by name.

#include <string>
#include <string_view>
#include <vector>

#include "deptrack/core/time.hpp"
#include "deptrack/fusion/filter.hpp"
#include "deptrack/geo/geodesy.hpp"

namespace deptrack::fusion {

// The header line above, without newline.
std::string FusedCsvHeader();

// Whether each state has two cameras' support: within ±window_s (same
// segment) measurements of at least two different cameras were merged.
// Where only one camera saw the aircraft, its range comes from the motion
// model alone (a bearings-only extrapolation): the CSV marks such states
// "<kind>_mono", and `deptrack evaluate` leaves them out unless asked.
inline constexpr double kStereoWindowS = 1.0;
std::vector<bool> StereoSupported(const std::vector<FusedState>& states, double window_s);
// Header and rows, each line ending in '\n'. `kind` must be "filtered" or
// "smoothed" (InputError otherwise).
std::string FusedCsv(const std::vector<FusedState>& states, const geo::LocalFrame& frame,
                     const geo::RunwayFrame& runway, TimeBase base, std::string_view kind);
// Writes to a temporary file beside `path` and renames it over `path`, so a
// reader never sees half a file. Throws InputError when it cannot.
void WriteFusedCsv(const std::string& path, const std::vector<FusedState>& states,
                   const geo::LocalFrame& frame, const geo::RunwayFrame& runway, TimeBase base,
                   std::string_view kind);

}  // namespace deptrack::fusion
