// A calibration file checked against the site file it is used with.
#include "deptrack/calib/site_consistency.hpp"

#include <fmt/format.h>

#include <stdexcept>

#include "deptrack/core/error.hpp"
#include "deptrack/site/site.hpp"

namespace deptrack::calib {

void CheckCalibrationAgainstSite(const camera::CameraCalibration& cal,
                                 const std::string& calibration_path, const site::Site& site,
                                 const SiteConsistencyLimits& limits) {
  const std::string& site_path = site.source.empty() ? site.name : site.source;
  const site::CameraInstall* install = nullptr;
  std::string names;
  for (const auto& c : site.cameras) {
    names += (names.empty() ? "" : ", ") + c.name;
    if (c.name == cal.name) install = &c;
  }
  if (install == nullptr) {
    throw ConfigError(fmt::format(
        "{}: the calibration is of camera '{}', which {} does not have (its cameras: {}); the "
        "calibration belongs to another site, or the camera was renamed",
        calibration_path, cal.name, site_path, names.empty() ? "none" : names));
  }
  if (cal.image.width != install->image_width || cal.image.height != install->image_height) {
    throw ConfigError(fmt::format(
        "{}: camera '{}' is calibrated for {}x{} pixel images, but {} says its images are {}x{}; "
        "recalibrate with the camera's current resolution or correct the site file",
        calibration_path, cal.name, cal.image.width, cal.image.height, site_path,
        install->image_width, install->image_height));
  }
  const geo::LocalFrame site_frame = site.Frame();
  const double origin_m =
      (geo::EcefFromLla(cal.frame_origin) - geo::EcefFromLla(site_frame.origin())).norm();
  if (!(origin_m <= limits.max_origin_mismatch_m)) {
    throw ConfigError(fmt::format(
        "{}: camera '{}' is calibrated in an ENU frame whose origin is {:.3f} m from the origin "
        "of {} (limit {:.3f} m); recalibrate in the site's frame",
        calibration_path, cal.name, origin_m, site_path, limits.max_origin_mismatch_m));
  }
  Eigen::Vector3d center_cal;
  std::string model;
  if (cal.pinhole) {
    center_cal = cal.pinhole->position_enu_m;
    model = "pinhole position";
  } else if (cal.dlt) {
    try {
      center_cal = camera::Dlt(*cal.dlt).Center();
    } catch (const std::invalid_argument& e) {
      throw ConfigError(fmt::format("{}: the DLT of camera '{}' is not a camera: {}",
                                    calibration_path, cal.name, e.what()));
    }
    model = "DLT centre";
  } else {
    throw ConfigError(
        fmt::format("{}: camera '{}' has neither a pinhole nor a DLT", calibration_path, cal.name));
  }
  // Into the site's frame (the origins may differ by up to the limit).
  const Eigen::Vector3d center =
      site_frame.EnuFromLla(geo::LocalFrame(cal.frame_origin).LlaFromEnu(center_cal));
  CalibrationOptions survey_only;
  survey_only.use_hardware_prior = false;
  const CameraPriors priors = PriorsFromSite(site, cal.name, survey_only);
  const Eigen::Vector3d surveyed = *priors.position_enu_m;
  const double d = (center - surveyed).norm();
  if (!(d <= limits.max_position_offset_m)) {
    throw ConfigError(fmt::format(
        "{}: the {} of camera '{}' (E {:.2f}, N {:.2f}, U {:.2f} m) is {:.2f} m from its surveyed "
        "position in {} (survey point '{}' + {:g} m mount height: E {:.2f}, N {:.2f}, U {:.2f} m; "
        "limit {:.2f} m); the calibration is probably another camera's, or the survey point is "
        "wrong",
        calibration_path, model, cal.name, center.x(), center.y(), center.z(), d, site_path,
        install->point, install->mount_height_m, surveyed.x(), surveyed.y(), surveyed.z(),
        limits.max_position_offset_m));
  }
}

}  // namespace deptrack::calib
