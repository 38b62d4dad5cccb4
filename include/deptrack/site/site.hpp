#pragma once
// The site file (TOML): surveyed points with explicit height unit and datum,
// the ENU origin, the runway ends, and each camera's installation (box,
// aim point, sensor and lens). One loader, one Validate, unknown keys are
// errors. Format documented in README.md ("Site file"); the KOKC example of
// the dissertation's Table 1 ships as config/kokc_17r.toml.

#include <optional>
#include <string>
#include <vector>

#include "deptrack/geo/geodesy.hpp"

namespace deptrack::site {

// Valid ranges of the site file's quantities (README "Valid ranges"); the
// loader and Site::Validate reject anything outside them, and NaN and
// infinity always. The command-line overrides of the same quantities use
// the same bounds.
namespace limits {
inline constexpr double kMaxLatDeg = 90.0;
inline constexpr double kMaxLonDeg = 180.0;
// A survey point's height as given (either datum), metres; in feet
// -1640.4 ... 32808.4.
inline constexpr double kSurveyHeightMinM = -500.0;
inline constexpr double kSurveyHeightMaxM = 10000.0;
inline constexpr double kMaxGeoidSeparationM = 120.0;  // |N|; the geoid spans -106 ... +85 m
inline constexpr double kMaxPointDistanceM = 50000.0;  // every survey point from the origin
inline constexpr double kRunwayMinM = 100.0;           // start to departure end
inline constexpr double kRunwayMaxM = 6000.0;
inline constexpr double kClearwayMaxM = 600.0;          // DER to clearway end, along
inline constexpr double kMaxObstacleAccuracyM = 100.0;  // [[obstacle]] accuracy_m
inline constexpr double kMaxRunwaySlope = 0.05;         // height difference of the ends / length
inline constexpr double kMaxMountHeightM = 100.0;       // |mount_height_m|
inline constexpr int kImageMinPx = 16;                  // each side
inline constexpr int kImageMaxPx = 16384;
inline constexpr double kPixelPitchMinUm = 0.5;
inline constexpr double kPixelPitchMaxUm = 100.0;
inline constexpr double kFocalLengthMinMm = 1.0;
inline constexpr double kFocalLengthMaxMm = 2000.0;
inline constexpr double kPixelNoiseMinPx = 0.01;
inline constexpr double kPixelNoiseMaxPx = 100.0;
inline constexpr double kBaselineMinM = 1.0;  // lens to lens, the first two cameras
inline constexpr double kBaselineMaxM = 10000.0;
}  // namespace limits

struct SurveyPoint {
  std::string name;
  geo::Lla lla;        // converted: ellipsoidal metres
  geo::Height height;  // as given in the file
};

// The site file requires name, point, image_width, image_height,
// pixel_pitch_um and focal_length_mm; the other fields default as below.
struct CameraInstall {
  std::string name;                // "master", "remote", "side"
  std::string point;               // survey point of the box
  std::string aim_point;           // survey point the optical axis is aimed at ("" = none)
  double mount_height_m = 0;       // lens above the surveyed box point, metres
  int image_width = 640;           // pixels
  int image_height = 480;          // pixels
  double pixel_pitch_um = 5.0;     // micrometres
  double focal_length_mm = 41.67;  // nominal lens focal length
  double pixel_noise_px = 0.5;     // one-sigma centroid noise for planning
  // The pixel the aim point should appear at, as the dissertation aligned the
  // waypoint to pixel (320, 440); the optical axis is turned accordingly.
  double aim_u_px = -1;  // -1 = image centre
  double aim_v_px = -1;

  double focal_px() const { return focal_length_mm * 1000.0 / pixel_pitch_um; }
};

// An obstacle the departure analysis measures clearance to: the survey
// point of its top, and how well that is known.
struct SiteObstacle {
  std::string name;         // defaults to the point's name
  std::string point;        // survey point of the obstacle's top
  double accuracy_m = 0.0;  // one sigma of the top's position (each axis), [0, 100]
};

// Thread-compatible value; const methods may be called from several threads.
struct Site {
  std::string name;
  std::string source;             // file path it was loaded from
  double geoid_separation_m = 0;  // N: h_ellipsoid = H_msl + N; required if any MSL height
  bool geoid_separation_given = false;
  std::string origin_point;  // survey point used as ENU origin
  std::vector<SurveyPoint> points;
  std::string runway_name;
  std::string runway_start;          // survey point where the take-off roll starts
  std::string runway_departure_end;  // survey point of the DER
  // Survey point of the clearway's far end ("" = none). The departure
  // criteria's DER elevation is the higher of it and the DER.
  std::string runway_clearway_end;
  std::vector<SiteObstacle> obstacles;
  std::vector<CameraInstall> cameras;

  const SurveyPoint& Point(const std::string& name) const;     // throws InputError
  const CameraInstall& Camera(const std::string& name) const;  // throws InputError
  geo::LocalFrame Frame() const;                               // ENU about origin_point
  geo::RunwayFrame Runway() const;
  // Empty when valid, else a message naming the key: every value within
  // its range (limits above), names that exist, and consistency (runway
  // length and slope, points near the origin, the stereo baseline).
  std::string Validate() const;
};

// Throw ConfigError (an InputError) naming the file, line and key: TOML
// syntax, unknown keys, wrong types, missing required keys, MSL heights
// without [site] geoid_separation_m, and anything Validate() rejects.
Site LoadSite(const std::string& path);
Site SiteFromToml(const std::string& text, const std::string& source_name);

// The effective values (defaults filled in, heights also in ellipsoidal
// metres as comments) as a site file that SiteFromToml reads back unchanged.
std::string Describe(const Site& site);

// The installation geometry that §4.4 of the dissertation derives.
struct CameraGeometry {
  std::string name;
  Eigen::Vector3d position_enu_m;                       // lens: box point raised by mount_height_m
  Eigen::Vector3d aim_enu_m = Eigen::Vector3d::Zero();  // aim point (zero if none)
  double range_to_aim_m = 0;                            // lens → aim point, 3-D
  // Unit optical axis in ENU, zero roll, turned so that the aim point lands
  // on pixel (aim_u_px, aim_v_px) (the image centre when those are -1). With
  // pitch = -depression_deg it is the camera::Attitude of the installation.
  Eigen::Vector3d axis_enu = Eigen::Vector3d::UnitY();
  // Bearing of the optical axis (camera → aim point), degrees from north.
  double axis_bearing_deg = 0;
  // Toe-in: horizontal angle between the optical axis and the runway
  // departure direction, degrees, positive when the axis turns toward the
  // centreline.
  double toe_in_deg = 0;
  // The dissertation's simplified figure atan(|E_box| / |N_aim|).
  double toe_in_dissertation_deg = 0;
  double depression_deg = 0;            // elevation of the axis below horizontal
  double offset_from_centreline_m = 0;  // positive right of departure direction
  double horizontal_fov_deg = 0;
  double vertical_fov_deg = 0;
  double focal_px = 0;  // focal length over pixel pitch
};
struct InstallationGeometry {
  double baseline_m = 0;  // distance between the first two cameras, 3-D
  double baseline_horizontal_m = 0;
  std::vector<CameraGeometry> cameras;
};
// Cameras without an aim point get axis_enu along the runway departure
// direction. Throws InputError if the site does not Validate().
InstallationGeometry ComputeInstallationGeometry(const Site& site);

}  // namespace deptrack::site
