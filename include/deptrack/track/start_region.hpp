#pragma once
// Where in a camera's image a departure's track can start: the image of the
// runway corridor (the centreline from the runway start to the DER, from
// the surface to a few tens of metres up, where the aircraft rolls, rotates
// and lifts off), taken from the camera's calibration. Replacing the fixed
// "left side of the image" default with this makes each camera search where
// the runway actually is in its view, whichever side it stands on.

#include <optional>

#include "deptrack/camera/camera.hpp"
#include "deptrack/geo/geodesy.hpp"
#include "deptrack/track/tracker.hpp"

namespace deptrack::track {

struct CorridorOptions {
  double max_height_m = 30.0;  // top of the corridor above the runway frame, metres
  double step_m = 20.0;        // sampling along the centreline, metres
  int margin_px = 24;          // added around the projected corridor, pixels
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
