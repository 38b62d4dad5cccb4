#pragma once
// The KOKC site's nominal cameras (plan::MakeNominalCamera) and a light
// twin's departure from brake release (sim::SimulateDeparture at 60 Hz):
// what tests of the pipeline and of the stereo geometry draw from.
#include <vector>

#include "deptrack/camera/camera.hpp"
#include "deptrack/sim/flight.hpp"
#include "deptrack/site/site.hpp"

namespace deptrack::testing {

struct NominalDeparture {
  site::Site site;
  camera::Pinhole master, remote;
  camera::ImageSize image;
  std::vector<sim::StateEnu> states;
  TimeNs t_begin = 0;  // the first instant it is airborne and in both images
  NominalDeparture();
};

}  // namespace deptrack::testing
