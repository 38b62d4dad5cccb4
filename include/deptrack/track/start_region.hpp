#pragma once
// Where in a camera's image a departure's track can start: the image of the
// departure corridor (the centreline from the runway start to beyond the
// DER, from the surface up to a climb envelope, where the aircraft rolls,
// lifts off and climbs out), taken from the camera's calibration. The
// KOKC cameras look up the departure path, so a light aircraft that climbs
// early first appears at the side of the image, not over the runway. Replacing the fixed
// "left side of the image" default with this makes each camera search where
// the runway actually is in its view, whichever side it stands on.

#include <optional>

#include "deptrack/camera/camera.hpp"
#include "deptrack/geo/geodesy.hpp"
#include "deptrack/track/tracker.hpp"

namespace deptrack::track {

struct CorridorOptions {
  double base_height_m = 30.0;   // top of the corridor at the runway start, metres
  double max_gradient = 0.10;    // ... rising this much per metre from the start
  double beyond_der_m = 3000.0;  // how far past the DER the corridor runs, metres
  double step_m = 20.0;          // sampling along the centreline, metres
  int margin_px = 24;            // added around the projected corridor, pixels
};

// The bounding box (in pixels, clipped to the image) of the corridor's
// projection; nullopt when no part of the corridor is in the image.
std::optional<io::PixelBox> RunwayCorridorBox(const camera::Camera& camera, camera::ImageSize image,
                                              const geo::RunwayFrame& runway,
                                              const CorridorOptions& options = {});

// `options` with start_region = kRect on the corridor box; unchanged (and
// false returned through `applied`) when the corridor is not in view.
TrackerOptions WithRunwayStartRegion(const TrackerOptions& options, const camera::Camera& camera,
                                     camera::ImageSize image, const geo::RunwayFrame& runway,
                                     bool* applied = nullptr);

}  // namespace deptrack::track
