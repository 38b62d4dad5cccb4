#include "deptrack/track/start_region.hpp"

#include <algorithm>
#include <cmath>

namespace deptrack::track {

std::optional<io::PixelBox> RunwayCorridorBox(const camera::Camera& camera, camera::ImageSize image,
                                              const geo::RunwayFrame& runway,
                                              const CorridorOptions& options) {
  double u0 = image.width, v0 = image.height, u1 = -1, v1 = -1;
  const double length = runway.length_m();
  // The runway frame as an affine map (its tangent plane; the earth's
  // curvature drops it by 2 m over 5 km, far inside the margin): the
  // corridor takes ~10⁶ samples.
  const Eigen::Vector3d origin = runway.EnuFromRunway({0.0, 0.0, 0.0});
  const Eigen::Vector3d along_axis = runway.EnuFromRunway({1000.0, 0.0, 0.0}) - origin;
  const Eigen::Vector3d cross_axis = runway.EnuFromRunway({0.0, 1000.0, 0.0}) - origin;
  const Eigen::Vector3d up_axis = runway.EnuFromRunway({0.0, 0.0, 1000.0}) - origin;
  auto enu = [&](double along, double cross, double up) {
    return Eigen::Vector3d(origin +
                           (along * along_axis + cross * cross_axis + up * up_axis) / 1000.0);
  };
  const double total = length + options.beyond_der_m;
  const int n = std::max(2, static_cast<int>(std::ceil(total / options.step_m)) + 1);
  for (int i = 0; i < n; ++i) {
    const double from_start = total * i / (n - 1);
    // The runway surface falls linearly from the start to the DER.
    const double surface = runway.start_height_m() * std::max(0.0, 1.0 - from_start / length);
    const double top = options.base_height_m + options.max_gradient * from_start;
    // Fine in height near the runway (near the cameras a few metres span
    // many rows), at most 16 levels higher up.
    const int levels = std::clamp(static_cast<int>(std::ceil(top / 2.0)), 2, 16);
    const double half_width =
        options.half_width_m + std::tan(options.splay_deg * M_PI / 180.0) *
                                   std::max(0.0, from_start - options.splay_start_m);
    // Across every 50 m and up at every level: the box is the hull of the
    // samples that fall in the image (the corridor may be wider than the
    // view, so its edges alone would miss it).
    const int across = std::max(2, static_cast<int>(std::ceil(2.0 * half_width / 50.0)));
    for (int a = 0; a <= across; ++a) {
      const double cross = -half_width + 2.0 * half_width * a / across;
      for (int level = 0; level <= levels; ++level) {
        const double h = top * level / levels;
        const auto px = camera.Project(enu(from_start - length, cross, surface + h));
        if (!px || !image.Contains(*px)) continue;
        u0 = std::min(u0, px->x());
        u1 = std::max(u1, px->x());
        v0 = std::min(v0, px->y());
        v1 = std::max(v1, px->y());
      }
    }
  }
  if (u1 < 0) return std::nullopt;
  const int x0 = std::max(0, static_cast<int>(std::floor(u0)) - options.margin_px);
  const int y0 = std::max(0, static_cast<int>(std::floor(v0)) - options.margin_px);
  const int x1 = std::min(image.width, static_cast<int>(std::ceil(u1)) + options.margin_px + 1);
  const int y1 = std::min(image.height, static_cast<int>(std::ceil(v1)) + options.margin_px + 1);
  return io::PixelBox{x0, y0, x1 - x0, y1 - y0};
}

TrackerOptions WithRunwayStartRegion(const TrackerOptions& options, const camera::Camera& camera,
                                     camera::ImageSize image, const geo::RunwayFrame& runway,
                                     bool* applied) {
  const auto box = RunwayCorridorBox(camera, image, runway);
  if (applied) *applied = box.has_value();
  if (!box) return options;
  TrackerOptions o = options;
  o.start_region = StartRegion::kRect;
  o.start_rect_x_px = box->x;
  o.start_rect_y_px = box->y;
  o.start_rect_width_px = box->width;
  o.start_rect_height_px = box->height;
  return o;
}

}  // namespace deptrack::track
