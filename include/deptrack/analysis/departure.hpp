#pragma once
// Departure analysis: a smoothed 3-D track turned into a runway-relative
// profile, and that profile held against the departure design criteria
// (FAA TERPS or ICAO PANS-OPS) with the uncertainty of every figure. Pure
// functions; the I/O (reading a departure folder, writing the results)
// is in departure_io.hpp.
//
// Conventions (README "deptrack analyze"):
// - The profile's height is above the DER elevation E: the higher of the
//   DER and the clearway end (site file), ellipsoidal. Along and cross are
//   the runway frame's (geo::RunwayFrame): along from the DER, positive
//   beyond it; cross right of the departure direction.
// - Track distance is the distance flown over the ground from the point
//   where the track crosses the DER (along = 0); before it, it is along.
// - A figure's σ is one standard deviation of its error. A criterion is
//   decided only when its margin is at least decision_sigma · σ from zero:
//   pass when margin ≥ kσ, fail when margin ≤ −kσ, undecided between.
// - A figure the track cannot give (it starts after the DER, it ends before
//   the height or distance a criterion needs) has no value and says why.

#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "deptrack/core/time.hpp"
#include "deptrack/geo/geodesy.hpp"

namespace deptrack::site {
struct Site;
}

namespace deptrack::analysis {

inline constexpr double kFtPerM = 1.0 / 0.3048;
inline constexpr double kMPerNm = 1852.0;
inline constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

enum class CriteriaSet { kTerps, kPansOps };
std::string_view ToString(CriteriaSet c);  // "terps", "pans-ops"
std::optional<CriteriaSet> ParseCriteriaSet(std::string_view s);

// The design figures of a criteria set, SI units.
struct Criteria {
  CriteriaSet set = CriteriaSet::kTerps;
  std::string name;                  // "FAA TERPS", "ICAO PANS-OPS"
  double der_crossing_height_m = 0;  // height assumed over the DER: 35 ft / 5 m
  double min_gradient = 0;           // climb gradient, m/m: 200 ft/NM / 3.3 %
  double gradient_origin_m = 0;      // height the gradient is measured from at the DER: 0 / 5 m
  double surface_origin_m = 0;       // obstacle surface height at the DER: 0 / 5 m
  double surface_gradient = 0;       // 40:1 (152 ft/NM) / 2.5 % OIS
  std::string surface_name;          // "40:1 OCS", "2.5 % OIS"
  double min_turn_height_m = 0;      // 400 ft / 120 m
  double area_half_width_m = 0;      // initial climb area at the DER: 500 ft / 150 m
  double area_splay_deg = 15;        // each side
  // Obstacle: TERPS's required gradient (O − E)/(0.76 d); PANS-OPS's
  // (O − E − 5 m)/d + 0.8 %.
  double obstacle_roc_fraction = 0;  // TERPS 0.24 (of d): gradient = h/((1-f) d)
  double obstacle_moc_gradient = 0;  // PANS-OPS 0.008
};
Criteria CriteriaFor(CriteriaSet set);

struct AnalysisOptions {
  CriteriaSet criteria = CriteriaSet::kTerps;
  // Climb-gradient segments in track distance from the DER, NM; a segment
  // starting at 0 is measured from the criteria's gradient origin (the DER
  // elevation for TERPS), others between the aircraft's own heights.
  std::vector<std::pair<double, double>> segments_nm = {{0.0, 1.0}, {1.0, 2.0}, {0.0, 2.0}};
  double decision_sigma = 3.0;            // k of the pass/fail/undecided rule, [1, 10]
  double turn_heading_change_deg = 15.0;  // first turn: ground track this far off the runway's
  // States one camera only supported (status *_mono): their range is not
  // bounded by their σ, so they are left out unless asked.
  bool include_monocular = false;
  // Returns "" when valid, else a message naming the option.
  std::string Validate() const;
};

// One state of the track in the runway frame. Every σ is one sigma, SI.
struct ProfilePoint {
  TimeNs t = 0;
  double along_m = 0, cross_m = 0, height_m = 0;  // height above E
  double track_distance_m = 0;
  double sigma_along_m = 0, sigma_cross_m = 0, sigma_height_m = 0;
  double ground_speed_mps = 0, sigma_ground_speed_mps = 0;
  double climb_rate_mps = 0, sigma_climb_rate_mps = 0;
  double track_deg = 0, sigma_track_deg = 0;  // ground track, true, [0, 360)
  double lat_deg = 0, lon_deg = 0, h_ellipsoid_m = 0;
  int segment = 0;
};

// A track as the analysis takes it: ENU states of the site frame with full
// position covariance and velocity covariance (the fused CSV's columns).
struct TrackState {
  TimeNs t = 0;
  Eigen::Vector3d p_enu_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d v_enu_mps = Eigen::Vector3d::Zero();
  Eigen::Matrix3d p_cov_m2 = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d v_cov = Eigen::Matrix3d::Zero();
  int segment = 0;
};

struct Obstacle {
  std::string name;
  geo::Lla top;        // WGS-84, ellipsoidal height of its top
  double sigma_m = 0;  // survey accuracy of the top, one sigma (site file)
};

// The runway the analysis measures against.
struct RunwayGeometry {
  geo::LocalFrame frame;  // the site's ENU frame
  geo::RunwayFrame runway;
  double elevation_offset_m = 0;  // E minus the DER's ellipsoidal height (≥ 0)
  double geoid_separation_m = 0;  // N, for MSL heights in exports
  std::vector<Obstacle> obstacles;
};
// From a site file: its runway, clearway end and obstacles.
RunwayGeometry RunwayGeometryFromSite(const site::Site& site);

struct Profile {
  TimeBase base = TimeBase::kUnixEpoch;
  std::vector<ProfilePoint> points;
  bool starts_after_der = false;  // the first state is already beyond the DER
};
// Throws InputError when the track has fewer than two states, a time goes
// backwards, or a value is not finite.
Profile MakeProfile(const std::vector<TrackState>& track, TimeBase base,
                    const RunwayGeometry& geometry);

enum class Verdict {
  kPass,
  kFail,
  kUndecided,     // the margin is inside decision_sigma · σ
  kNotDecidable,  // the track cannot tell (note says why)
  kInfo,          // a figure without a criterion
};
std::string_view ToString(Verdict v);  // "pass", "fail", "undecided", "not-decidable", "info"

struct Figure {
  std::string key;    // stable identifier: "der_crossing_height", "gradient_0_1nm", ...
  std::string label;  // for people
  std::string unit;  // unit of value, sigma, limit and margin: "ft", "ft/NM", "%", "m", "kt", "deg"
  double value = kNaN, sigma = kNaN;
  double limit = kNaN;                        // the criterion's figure (NaN: none)
  double margin = kNaN, margin_sigma = kNaN;  // positive = on the safe side
  Verdict verdict = Verdict::kInfo;
  std::string note;                              // why it is not decidable, or where it was found
  double at_along_m = kNaN, at_height_m = kNaN;  // where (runway frame), when it is a point
  TimeNs at_t = 0;
  bool has_time = false;
};

struct DepartureAnalysis {
  Criteria criteria;
  AnalysisOptions options;
  Profile profile;
  std::vector<Figure> figures;
  // Keys of the criteria that failed, are undecided, and that the track
  // cannot decide (figures without a criterion are in none).
  std::vector<std::string> failed, undecided, not_decidable;
  const Figure* Find(std::string_view key) const;
};

// Throws InputError for a track that cannot be analysed: fewer than two
// states, or one that never leaves the runway (no state 3σ above it).
DepartureAnalysis Analyze(const Profile& profile, const RunwayGeometry& geometry,
                          const AnalysisOptions& options);

}  // namespace deptrack::analysis
