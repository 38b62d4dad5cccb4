#pragma once
// Consistency of a loaded calibration file with the site file it is used
// with: the same camera, the same image size, the same ENU frame, and a
// camera centre near the surveyed box. Commands that read calibrations
// together with a site (triangulate, replay) call it right after loading,
// before any work.

#include <string>

#include "deptrack/calib/calibrate.hpp"
#include "deptrack/camera/calibration_file.hpp"

namespace deptrack::site {
struct Site;
}

namespace deptrack::calib {

struct SiteConsistencyLimits {
  // Largest distance, metres, of the calibrated camera centre from the
  // site's survey point of that camera plus its mount height: the fit's own
  // refusal limit for the default survey prior (kMaxPriorDeviationSigma ×
  // CalibrationOptions::position_sigma_m = 5 × 0.5 m).
  double max_position_offset_m = kMaxPriorDeviationSigma * 0.5;
  // Largest distance, metres, between the calibration's ENU origin and the
  // site's (the models are only valid in their own frame).
  double max_origin_mismatch_m = 0.01;
};

// Throws ConfigError, naming `calibration_path` and site.source, when
//  - the site has no camera named cal.name;
//  - cal.image differs from the site camera's image_width × image_height;
//  - cal.frame_origin is more than limits.max_origin_mismatch_m from the
//    site's ENU origin;
//  - the camera centre (the pinhole's position when the file holds a
//    pinhole, else the DLT's centre) lies more than
//    limits.max_position_offset_m from the surveyed position (compared in
//    the site's frame).
// Returns normally when everything agrees.
void CheckCalibrationAgainstSite(const camera::CameraCalibration& cal,
                                 const std::string& calibration_path, const site::Site& site,
                                 const SiteConsistencyLimits& limits = {});

}  // namespace deptrack::calib
