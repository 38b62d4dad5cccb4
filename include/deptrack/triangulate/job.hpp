#pragma once
// A whole offline triangulation run (`deptrack triangulate`): calibrated
// cameras + 2-D tracks + site → paired instants → 3-D rows and a summary.
// The command only reads the files and prints; this is the logic.
//
// Pure function of its inputs; thread-compatible value types.

#include <string>
#include <vector>

#include "deptrack/camera/calibration_file.hpp"
#include "deptrack/io/tracks.hpp"
#include "deptrack/site/site.hpp"
#include "deptrack/triangulate/output.hpp"
#include "deptrack/triangulate/pairing.hpp"
#include "deptrack/triangulate/systematic.hpp"
#include "deptrack/triangulate/triangulate.hpp"

namespace deptrack::triangulate {

struct JobOptions {
  Method method = Method::kOptimal;
  double pixel_sigma_px = 0.5;  // one-sigma centroid noise of a detection, pixels
  PairingOptions pairing;
  Options triangulation;
  // Shift each camera's stamps by its calibration's clock offset (video stamp
  // + offset = GPS time) before pairing, so the points are stamped in GPS
  // time and the cameras' clocks agree.
  bool apply_clock_offsets = true;
  // Largest distance between a calibration's ENU origin and the site's, metres.
  double max_origin_mismatch_m = 0.01;
  // Add the errors every frame shares to each point's covariance
  // (systematic.hpp): the calibrations' covariance and the clock offsets'
  // σ, and the silhouette centroid's offset from the reference point.
  bool systematic_uncertainty = true;
  CentroidOffset centroid_offset = UnknownTypeCentroidOffset();
  std::string Validate() const;  // empty when valid, else names the field
};

struct JobResult {
  PairedTracks paired;
  std::vector<PointRow> rows;
  PointsSummary summary;
  std::vector<std::string> warnings;  // e.g. calibrations no track uses
  // The aircraft's size from the detections' boxes (MeasuredSizeM), m; 0
  // when not measured (or without systematic_uncertainty).
  double measured_size_m = 0.0;
};

// Throws ConfigError when a calibration's frame origin is more than
// max_origin_mismatch_m from the site's origin (the two ENU frames would
// differ), when a track has no calibration of its name, or when the options
// are invalid; InputError from pairing (mixed time bases).
JobResult RunJob(const std::vector<camera::CameraCalibration>& calibrations,
                 const std::vector<io::Track2d>& tracks, const site::Site& site,
                 const JobOptions& options);

// The aircraft's size (SizeEstimate) from the boxes of the detections at
// each usable point's stamp (the cameras in `tracks`, `cameras` in the same
// order); 0 when too few have boxes.
double MeasuredSizeM(const std::vector<PointRow>& rows, const std::vector<io::Track2d>& tracks,
                     const std::vector<const camera::Camera*>& cameras);

// Adds model.Covariance() at each usable point (ok or small_angle, with a
// covariance) of its cameras, velocity from the neighbouring points, for
// the measured size (m; 0: none).
void AddSystematicCovariance(const SystematicModel& model, double pixel_sigma_px,
                             double measured_size_m, std::vector<PointRow>& rows);

// Distance between the calibration's and the site's ENU origins, metres.
double OriginMismatchM(const camera::CameraCalibration& cal, const site::Site& site);

// "rows 1234, 3-D points ..." lines for the command's output.
std::string FormatSummary(const PointsSummary& s, int rejected_input_lines);

}  // namespace deptrack::triangulate
