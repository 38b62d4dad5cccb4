#pragma once
// A rendered departure for tests that need real video files: the default
// KOKC scenario, both cameras' MJPEG AVI files (15 fps, with their stamp
// sidecars) from the first instant the aircraft is well inside both
// images, `seconds` long, the cameras' clocks `clock_offset_s` behind GPS;
// and the true calibrations (with that clock offset).
#include <string>
#include <vector>

#include "deptrack/camera/calibration_file.hpp"
#include "deptrack/sim/scenario.hpp"
#include "deptrack/site/site.hpp"
#include "support/support.hpp"

namespace deptrack::testing {

struct DepartureClip {
  TempDir dir;
  site::Site site = site::LoadSite(RepoPath("config/kokc_17r.toml"));
  sim::Scenario scenario;
  std::vector<camera::CameraCalibration> cals;
  std::vector<std::string> videos;
  TimeNs t_start = 0;

  DepartureClip(double seconds, double clock_offset_s);
};

}  // namespace deptrack::testing
