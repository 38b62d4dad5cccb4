#pragma once
// Installation planner: for a site's cameras (survey, lens, aim) the part of
// the departure corridor that every camera sees, and the Cramér-Rao σ of a
// triangulated point there for the cameras' pixel noise, so that lens and
// aim can be chosen before going to the runway.
//
// Grid coordinates (runway frame, metres):
//   range_m  : along-track distance from the boxes (the mean along-track
//              position of the planned cameras), positive in the departure
//              direction; along_m = boxes_along_m + range_m is measured from
//              the departure end (DER) as in geo::RunwayFrame;
//   cross_m  : offset from the extended centreline, positive right;
//   height_m : height above the runway (the DER's ellipsoidal height).
// σ are the square roots of the diagonal of the CRB rotated into the runway
// frame (along, cross, height).
//
// Pure functions of the site and options; thread-compatible value types.

#include <cstddef>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "deptrack/camera/camera.hpp"
#include "deptrack/site/site.hpp"

namespace deptrack::plan {

struct NominalOverrides {
  // Replaces every camera's focal_length_mm (millimetres).
  std::optional<double> focal_mm;
  // Replaces the aim: each camera's optical axis turned this many degrees
  // from the departure direction toward the centreline, i.e. aimed at the
  // centreline point |offset| / tan(toe_in) ahead of the camera (at the
  // runway-frame height of the site's aim point, 0 without one), which is
  // put at the camera's aim pixel.
  std::optional<double> toe_in_deg;
};

// The camera a site's installation describes: centre at the box's survey
// point plus mount_height_m up; focal focal_length_mm / pixel_pitch_um;
// principal point at the image centre ((w-1)/2, (h-1)/2); no distortion, no
// roll; yaw and pitch chosen so that the aim point projects exactly to
// (aim_u_px, aim_v_px) (the image centre for -1). Throws ConfigError when
// the camera or its points are unknown, or it has no aim point and no
// toe_in override.
camera::Pinhole MakeNominalCamera(const site::Site& site, const std::string& name,
                                  const NominalOverrides& overrides = {});
camera::ImageSize NominalImageSize(const site::Site& site, const std::string& name);

// Valid ranges of the planner's grid (README "Valid ranges"), checked by
// PlanOptions::Validate; the lens override uses the site file's focal
// length range.
inline constexpr double kMinRangeM = -10000.0;  // range_min_m, range_max_m from the boxes
inline constexpr double kMaxRangeM = 50000.0;
inline constexpr double kMinRangeStepM = 1.0;
inline constexpr double kMaxRangeStepM = 10000.0;
inline constexpr double kMinHeightM = -100.0;  // each of heights_m, above the runway
inline constexpr double kMaxHeightM = 10000.0;
inline constexpr double kMaxCrossM = 10000.0;    // |each of cross_m|
inline constexpr std::size_t kMaxListSize = 64;  // heights_m, cross_m
inline constexpr double kMaxCells = 1e6;         // ranges × heights × cross offsets
inline constexpr double kMaxOverlapSamples = 1e7;

struct PlanOptions {
  std::vector<std::string> cameras;  // empty: the site's first two cameras
  double range_min_m = 0.0;          // grid of range from the boxes, metres
  double range_max_m = 8000.0;
  double range_step_m = 250.0;
  std::vector<double> heights_m = {0, 50, 100, 200, 300, 500};  // above the runway
  std::vector<double> cross_m = {0, -100, 100};                 // first entry: the table's offset
  double overlap_step_m = 10.0;  // resolution of the overlap intervals, metres
  NominalOverrides overrides;
  std::string Validate() const;  // empty when valid, else names the field
};

struct PlanCell {
  double range_m = 0, cross_m = 0, height_m = 0;
  double along_m = 0;  // from the DER
  Eigen::Vector3d p_enu_m = Eigen::Vector3d::Zero();
  std::vector<bool> in_image;  // per planned camera
  bool all_see = false;        // inside every camera's image
  bool has_bound = false;      // false when behind a camera (σ are then 0)
  double sigma_along_m = 0, sigma_cross_m = 0, sigma_height_m = 0;
  double intersection_angle_deg = 0;
};

// Ranges (from the boxes, metres) where every camera sees the point, as
// closed intervals of grid samples at overlap_step_m.
struct Overlap {
  double height_m = 0;  // above the runway; unused when horizontal_only
  double cross_m = 0;
  bool horizontal_only = false;  // image columns only (rows ignored), at height 0
  std::vector<std::pair<double, double>> intervals_m;
};

struct PlannedCamera {
  std::string name;
  camera::Pinhole camera;
  camera::ImageSize image;
  double pixel_noise_px = 0.5;
  double toe_in_deg = 0;  // horizontal axis vs departure direction, + toward the centreline
  double cross_m = 0;     // box offset from the centreline, + right
};

struct Plan {
  std::string site_name;
  std::vector<PlannedCamera> cameras;
  double baseline_m = 0;     // between the first two cameras, 3-D
  double boxes_along_m = 0;  // along_m of range 0
  PlanOptions options;
  std::vector<PlanCell> cells;    // heights × cross × ranges, range fastest
  std::vector<Overlap> overlaps;  // horizontal-only centreline first, then heights × cross
  const PlanCell* Cell(double range_m, double height_m, double cross_m) const;  // exact grid match
};

// Throws ConfigError for an unusable site or options.
Plan MakePlan(const site::Site& site, const PlanOptions& options);

// A person-readable report: cameras, overlap intervals, and one table per
// σ component (range × height on the first cross offset).
std::string FormatPlan(const Plan& plan);
// Every grid cell, one line each, header
// range_m,along_m,cross_m,height_m,seen_by,all_see,sigma_along_m,sigma_cross_m,sigma_height_m,intersection_angle_deg
std::string PlanCsv(const Plan& plan);

}  // namespace deptrack::plan
