#pragma once
// Where in a camera's image a departure's track can start: the image of the
// departure corridor (along the runway from its start to beyond the DER,
// widening past the DER where a departure may turn, from the surface up to
// a climb envelope, where the aircraft rolls, lifts off and climbs out),
// taken from the camera's calibration. The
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
  double beyond_der_m = 5000.0;  // how far past the DER the corridor runs, metres
  // Half its width on the runway (the runway and a wing), metres, widening
  // by splay_deg each side from splay_start_m past the runway start, where
  // the climb envelope is 60 m up: a light aircraft may turn long before the
  // DER (a 45° splay holds a turn of up to 45° begun there).
  double half_width_m = 60.0;
  double splay_deg = 45.0;
  double splay_start_m = 300.0;
  double step_m = 20.0;  // sampling along the centreline, metres
  int margin_px = 24;    // added around the projected corridor, pixels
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
