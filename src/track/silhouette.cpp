// The silhouette measurement of a detected aircraft in a single frame
// (see TrackerOptions::silhouette).
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "deptrack/core/error.hpp"
#include "deptrack/track/tracker.hpp"

namespace deptrack::track {

namespace {

// Sides flagged with at least this many pixels of the silhouette (or of
// something crossing the border) are where the window must grow.
constexpr int kSideFlagPx = 2;

// One attempt in the window `window` (clipped to the image) around `box`;
// `grow` receives the sides (bits 0-3: top, bottom, left, right) across which the silhouette runs
// out of the window (none when it fits, or when it is cut by the image's own edge).
// With a `reference` (the static scene without the aircraft), the window is
// the frame's departure from it, offset to mid-grey, and the Coons patch
// below removes what is left of the scene (a change of light since the
// reference was taken): textured ground behind the aircraft then cancels.
std::optional<Silhouette> MeasureIn(const cv::Mat& plane, const cv::Mat& reference,
                                    const io::PixelBox& box, const cv::Rect& window, double sigma,
                                    double min_area_px, unsigned& grow, cv::Mat& residual_scratch) {
  grow = 0;
  const cv::Rect r = window & cv::Rect(0, 0, plane.cols, plane.rows);
  if (r.width < 8 || r.height < 8) return std::nullopt;
  cv::Mat roi = plane(r);
  if (!reference.empty()) {
    constexpr double kMidGrey = 128.0;
    cv::addWeighted(roi, 1.0, reference(r), -1.0, kMidGrey, residual_scratch, CV_8U);
    roi = residual_scratch;
  }
  constexpr int kRing = 2;  // border ring width, pixels

  // The background inside the window: the Coons patch of its border (each
  // side's profile, the mean of the kProfile pixels across it, blended
  // linearly between opposite sides, minus the bilinear blend of the
  // corners). It is exact for a plane, and for a structure that runs
  // straight across the window between its sides: a level horizon behind
  // the aircraft, readout banding, a vertical edge.
  constexpr int kProfile = 4;
  const int w = r.width, h = r.height;
  if (w < 2 * kProfile || h < 2 * kProfile) return std::nullopt;
  std::vector<float> side_top(static_cast<size_t>(w), 0.0F), side_bottom(side_top);
  std::vector<float> side_left(static_cast<size_t>(h), 0.0F), side_right(side_left);
  for (int i = 0; i < kProfile; ++i) {
    const auto* t = roi.ptr<std::uint8_t>(i);
    const auto* b = roi.ptr<std::uint8_t>(h - 1 - i);
    for (int x = 0; x < w; ++x) {
      side_top[static_cast<size_t>(x)] += t[x];
      side_bottom[static_cast<size_t>(x)] += b[x];
    }
  }
  for (int y = 0; y < h; ++y) {
    const auto* row = roi.ptr<std::uint8_t>(y);
    for (int i = 0; i < kProfile; ++i) {
      side_left[static_cast<size_t>(y)] += row[i];
      side_right[static_cast<size_t>(y)] += row[w - 1 - i];
    }
  }
  for (auto* v : {&side_top, &side_bottom, &side_left, &side_right})
    for (float& x : *v) x /= kProfile;
  // The profiles' pixels' residuals from their means measure the noise
  // (below); the patch is built from the profiles' running medians over
  // kMedianHalf pixels each way, which keep a step (the horizon) but drop
  // what crosses the border narrower than that (a bird, a noise spike)
  // instead of drawing it across the window.
  constexpr int kMedianHalf = 4;
  auto running_median = [](const std::vector<float>& v) {
    std::vector<float> out(v.size()), win;
    const int n = static_cast<int>(v.size());
    for (int i = 0; i < n; ++i) {
      win.assign(v.begin() + std::max(0, i - kMedianHalf),
                 v.begin() + std::min(n, i + kMedianHalf + 1));
      auto m = win.begin() + static_cast<std::ptrdiff_t>(win.size() / 2);
      std::nth_element(win.begin(), m, win.end());
      out[static_cast<size_t>(i)] = *m;
    }
    return out;
  };
  const std::vector<float> mean_top = side_top, mean_bottom = side_bottom, mean_left = side_left,
                           mean_right = side_right;
  side_top = running_median(mean_top);
  side_bottom = running_median(mean_bottom);
  side_left = running_median(mean_left);
  side_right = running_median(mean_right);
  const double c00 = 0.5 * (side_top.front() + side_left.front());
  const double c10 = 0.5 * (side_top.back() + side_right.front());
  const double c01 = 0.5 * (side_bottom.front() + side_left.back());
  const double c11 = 0.5 * (side_bottom.back() + side_right.back());
  auto background = [&](int x, int y) {
    const double u = static_cast<double>(x) / (w - 1), v = static_cast<double>(y) / (h - 1);
    return (1 - u) * side_left[static_cast<size_t>(y)] + u * side_right[static_cast<size_t>(y)] +
           (1 - v) * side_top[static_cast<size_t>(x)] + v * side_bottom[static_cast<size_t>(x)] -
           ((1 - u) * (1 - v) * c00 + u * (1 - v) * c10 + (1 - u) * v * c01 + u * v * c11);
  };
  // The noise: the residual of the profiles' pixels from their own side's
  // profile (MAD; a pixel's residual from the mean of kProfile independent
  // pixels including it has sqrt(1 - 1/kProfile) of their σ).
  std::vector<double> residual;
  residual.reserve(static_cast<size_t>(2 * kProfile * (w + h)));
  for (int i = 0; i < kProfile; ++i) {
    const auto* t = roi.ptr<std::uint8_t>(i);
    const auto* b = roi.ptr<std::uint8_t>(h - 1 - i);
    for (int x = 0; x < w; ++x) {
      residual.push_back(std::abs(t[x] - mean_top[static_cast<size_t>(x)]));
      residual.push_back(std::abs(b[x] - mean_bottom[static_cast<size_t>(x)]));
    }
  }
  for (int y = kProfile; y < h - kProfile; ++y) {
    const auto* row = roi.ptr<std::uint8_t>(y);
    for (int i = 0; i < kProfile; ++i) {
      residual.push_back(std::abs(row[i] - mean_left[static_cast<size_t>(y)]));
      residual.push_back(std::abs(row[w - 1 - i] - mean_right[static_cast<size_t>(y)]));
    }
  }
  auto mid = residual.begin() + static_cast<std::ptrdiff_t>(residual.size() / 2);
  std::nth_element(residual.begin(), mid, residual.end());
  const double noise = std::max(1.0, 1.4826 * *mid / std::sqrt(1.0 - 1.0 / kProfile));
  const double threshold = sigma * noise;

  // The patch takes for background whatever lies on the border, so an
  // object that crosses the window (a part of a bigger silhouette) would
  // vanish into it. A structure of the background either steps from one
  // level to another along a side (a horizon) or ramps between them (a
  // gradient); an object crossing a side departs from both of that side's
  // end levels in one direction. More than a few such pixels: the
  // silhouette runs out of the window.
  // (On a side that is the image's own edge the window cannot grow: the
  // aircraft is cut by the image edge.)
  const bool image_left = r.x == 0, image_top = r.y == 0;
  const bool image_right = r.x + r.width == plane.cols, image_bottom = r.y + r.height == plane.rows;
  // Counts per side of what runs out of the window -> the sides to grow
  // (none if it runs out across the image's own edge).
  auto flag = [&](const int(&n)[4]) {
    const bool at_image_edge[4] = {image_top, image_bottom, image_left, image_right};
    int total = 0, on_image_edge = 0;
    unsigned sides = 0;
    for (int i = 0; i < 4; ++i) {
      total += n[i];
      if (at_image_edge[i]) on_image_edge += n[i];
      if (n[i] >= kSideFlagPx && !at_image_edge[i]) sides |= 1u << i;
    }
    if (total <= 3) return false;  // fits
    grow = on_image_edge <= 3 ? (sides != 0 ? sides : 15u) : 0u;
    return true;
  };
  {
    int foreign[4] = {0, 0, 0, 0};
    const std::vector<float>* sides[4] = {&side_top, &side_bottom, &side_left, &side_right};
    for (int i = 0; i < 4; ++i) {
      const auto ends = std::minmax(sides[i]->front(), sides[i]->back());
      for (const float x : *sides[i])
        foreign[i] += x < ends.first - threshold || x > ends.second + threshold;
    }
    if (flag(foreign)) return std::nullopt;
  }

  // Departure from the background, of either sign: a silhouette lit by a
  // low sun is darker than the sky in parts and brighter in others (a fin
  // catching the light above a body in shade).
  cv::Mat dep(r.size(), CV_32F);
  for (int y = 0; y < r.height; ++y) {
    const auto* row = roi.ptr<std::uint8_t>(y);
    auto* out = dep.ptr<float>(y);
    for (int x = 0; x < r.width; ++x) out[x] = static_cast<float>(row[x] - background(x, y));
  }
  cv::Mat mask(r.size(), CV_8UC1);  // the kept parts (set below)
  // The parts of the silhouette. Isolated noise pixels are not the
  // aircraft: parts of fewer than kMinPart pixels go. The aircraft grows
  // from its main part (below) by the parts within kJoinGapFraction of its
  // size (its box's larger side): those of its tone that overlap the box
  // the caller gave (something else in the window, a bird passing, is
  // not), and those of the other tone (brighter than the background where
  // the aircraft's parts are darker, or the reverse) of at least
  // kJoinAreaFraction of its area and kJoinMinPartPx pixels: where the
  // shading of a two-tone silhouette crosses the sky's level a band of it
  // departs from nothing, and the fin lit by a low sun is a part apart
  // from the body in shade below it. A part of the same tone nearby but
  // outside the box is another object (a bird overtaking the aircraft).
  constexpr int kMinPart = 3;
  constexpr double kJoinAreaFraction = 0.05;
  constexpr int kJoinMinPartPx = 12;  // and of at least this many pixels
  constexpr double kJoinGapFraction = 0.5;
  cv::Mat bright(r.size(), CV_8UC1);  // the kept parts brighter than the background
  {
    // Dark and bright parts are labelled apart (where a silhouette darker
    // than the sky above a horizon is brighter than the ground below it,
    // its two tones touch), then numbered together: the bright ones after
    // the dark ones.
    cv::Mat labels, stats, centroids, bright_labels, bright_stats;
    const int n_dark =
        cv::connectedComponentsWithStats(dep < -threshold, labels, stats, centroids, 8, CV_32S);
    const int n_bright = cv::connectedComponentsWithStats(dep > threshold, bright_labels,
                                                          bright_stats, centroids, 8, CV_32S);
    const int n = n_dark + n_bright - 1;
    if (n_bright > 1) {
      cv::vconcat(stats, bright_stats.rowRange(1, n_bright), stats);
      cv::Mat shifted;
      cv::add(bright_labels, cv::Scalar(n_dark - 1), shifted, bright_labels > 0, CV_32S);
      labels += shifted;
    }
    std::vector<std::uint8_t> keep(static_cast<size_t>(n), 0);
    const cv::Rect inner(box.x - r.x, box.y - r.y, box.width, box.height);
    auto part_of = [&](int i) {
      return cv::Rect(stats.at<int>(i, cv::CC_STAT_LEFT), stats.at<int>(i, cv::CC_STAT_TOP),
                      stats.at<int>(i, cv::CC_STAT_WIDTH), stats.at<int>(i, cv::CC_STAT_HEIGHT));
    };
    auto area_of = [&](int i) { return stats.at<int>(i, cv::CC_STAT_AREA); };
    // Each part's tone: the sign of its total departure.
    std::vector<double> tone(static_cast<size_t>(n), 0.0);
    for (int y = 0; y < r.height; ++y) {
      const auto* l = labels.ptr<int>(y);
      const auto* d = dep.ptr<float>(y);
      for (int x = 0; x < r.width; ++x)
        if (l[x] > 0) tone[static_cast<size_t>(l[x])] += d[x];
    }
    // The aircraft's tone is that of the part overlapping the box with the
    // largest total departure; the box's parts of that tone are the
    // aircraft. (A compressed image rings around a small dark target in
    // bright specks: those are not part of it.)
    int main_part = 0;
    for (int i = 1; i < n; ++i) {
      if (area_of(i) < kMinPart || (part_of(i) & inner).area() == 0) continue;
      if (main_part == 0 ||
          std::abs(tone[static_cast<size_t>(i)]) > std::abs(tone[static_cast<size_t>(main_part)]))
        main_part = i;
    }
    const double joined_tone = main_part > 0 ? tone[static_cast<size_t>(main_part)] : 0.0;
    cv::Rect joined;
    double joined_area = 0;
    if (main_part > 0) {
      keep[static_cast<size_t>(main_part)] = 1;
      joined = part_of(main_part);
      joined_area = area_of(main_part);
    }
    // From the main part the aircraft grows by the parts that reach it
    // (within kJoinGapFraction of its size): of its tone, those that
    // overlap the box too (the engines and wings apart from the body after
    // the threshold); of the other tone, the large ones. Something else of
    // its tone in a large box (specks far off) stays out.
    // Beyond this many parts the window is clutter: the joining (quadratic
    // in the parts) is skipped, and the parts of the main tone that
    // overlap the box are the aircraft.
    constexpr int kMaxJoinParts = 256;
    if (n > kMaxJoinParts && main_part > 0) {
      for (int i = 1; i < n; ++i) {
        if (area_of(i) < kMinPart || (part_of(i) & inner).area() == 0 ||
            (tone[static_cast<size_t>(i)] > 0) != (joined_tone > 0))
          continue;
        keep[static_cast<size_t>(i)] = 1;
      }
    }
    for (bool grew = joined.area() > 0 && n <= kMaxJoinParts; grew;) {
      grew = false;
      const int gap = static_cast<int>(kJoinGapFraction * std::max(joined.width, joined.height));
      const cv::Rect reach(joined.x - gap, joined.y - gap, joined.width + 2 * gap,
                           joined.height + 2 * gap);
      for (int i = 1; i < n; ++i) {
        if (keep[static_cast<size_t>(i)] || (part_of(i) & reach).area() == 0) continue;
        const bool same_tone = (tone[static_cast<size_t>(i)] > 0) == (joined_tone > 0);
        const bool joins = same_tone ? area_of(i) >= kMinPart && (part_of(i) & inner).area() > 0
                                     : area_of(i) >= kJoinMinPartPx &&
                                           area_of(i) >= kJoinAreaFraction * joined_area;
        if (!joins) continue;
        keep[static_cast<size_t>(i)] = 1;
        joined |= part_of(i);
        joined_area += area_of(i);
        grew = true;
      }
    }
    for (int y = 0; y < r.height; ++y) {
      const auto* l = labels.ptr<int>(y);
      auto* m = mask.ptr<std::uint8_t>(y);
      auto* b = bright.ptr<std::uint8_t>(y);
      for (int x = 0; x < r.width; ++x) {
        const auto part = static_cast<size_t>(l[x]);
        m[x] = keep[part] ? 255 : 0;
        b[x] = keep[part] && tone[part] > 0 ? 255 : 0;
      }
    }
  }
  // Silhouette pixels on the window's border ring, per side.
  {
    int on_edge[4] = {0, 0, 0, 0};
    for (int y = 0; y < r.height; ++y) {
      const auto* m = mask.ptr<std::uint8_t>(y);
      const bool top = y < kRing, bottom = y >= r.height - kRing;
      for (int x = 0; x < r.width; ++x) {
        const bool left = x < kRing, right = x >= r.width - kRing;
        if (!(top || bottom || left || right)) {
          x = r.width - kRing - 1;  // skip to the right-hand ring
          continue;
        }
        if (!m[x]) continue;
        on_edge[0] += top;
        on_edge[1] += bottom;
        on_edge[2] += left;
        on_edge[3] += right;
      }
    }
    if (flag(on_edge)) return std::nullopt;
  }
  // The box of the kept parts.
  int x0 = r.width, y0 = r.height, x1 = -1, y1 = -1;
  for (int y = 0; y < r.height; ++y) {
    const auto* m = mask.ptr<std::uint8_t>(y);
    for (int x = 0; x < r.width; ++x) {
      if (!m[x]) continue;
      x0 = std::min(x0, x);
      y0 = std::min(y0, y);
      x1 = std::max(x1, x);
      y1 = std::max(y1, y);
    }
  }
  if (x1 < 0) return std::nullopt;
  // The anti-aliased rim is below the threshold: one pixel around each
  // part counts too, by its departure in the part's own direction (noise
  // of either sign would otherwise add to the area).
  cv::Mat dark = mask & ~bright;
  cv::dilate(dark, dark, cv::Mat::ones(3, 3, CV_8U));
  cv::dilate(bright, bright, cv::Mat::ones(3, 3, CV_8U));
  cv::Mat along(r.size(), CV_32F);
  for (int y = 0; y < r.height; ++y) {
    const auto* dk = dark.ptr<std::uint8_t>(y);
    const auto* br = bright.ptr<std::uint8_t>(y);
    const auto* d = dep.ptr<float>(y);
    auto* a = along.ptr<float>(y);
    for (int x = 0; x < r.width; ++x)
      a[x] = std::max({dk[x] ? -d[x] : 0.0F, br[x] ? d[x] : 0.0F, 0.0F});
  }
  // The silhouette's full contrast where it is: 3/4 of the largest
  // departure within kContrastHalf pixels (interior noise stays above it).
  // Weights saturate there, so the centroid is that of the silhouette's
  // area (rim pixels count by how much of them it covers), not pulled
  // towards its most contrasted parts: an aircraft half in front of the
  // sky and half in front of the ground departs from each by another
  // amount.
  constexpr int kContrastHalf = 3;
  cv::Mat local_max;
  cv::dilate(along, local_max, cv::Mat::ones(2 * kContrastHalf + 1, 2 * kContrastHalf + 1, CV_8U));
  double sw = 0, swx = 0, swy = 0;
  for (int y = 0; y < r.height; ++y) {
    const auto* a = along.ptr<float>(y);
    const auto* lm = local_max.ptr<float>(y);
    for (int x = 0; x < r.width; ++x) {
      if (a[x] <= 0) continue;
      const double contrast = std::max(0.75 * lm[x], threshold);
      const double weight = std::min(1.0, a[x] / contrast);
      sw += weight;
      swx += weight * x;
      swy += weight * y;
    }
  }
  if (sw <= 0) return std::nullopt;
  Silhouette s;
  s.area_px = sw;
  if (s.area_px < min_area_px) return std::nullopt;
  s.px = {r.x + swx / sw, r.y + swy / sw};
  s.bbox = {r.x + x0, r.y + y0, x1 - x0 + 1, y1 - y0 + 1};
  return s;
}

// The window stops growing at this many pixels (a 1024 x 512 window, a
// 747's silhouette near a 1080p camera with room around it): the cost of a
// frame in clutter stays bounded.
constexpr double kMaxWindowPx = 1024.0 * 512.0;

}  // namespace

std::optional<Silhouette> MeasureSilhouette(const cv::Mat& plane, const io::PixelBox& box,
                                            int margin_px, double sigma, double min_area_px,
                                            const cv::Mat& reference) {
  if (!reference.empty() && (reference.size() != plane.size() || reference.type() != CV_8UC1)) {
    throw InputError(fmt::format(
        "silhouette: the reference image is {}x{} {}, the frame {}x{} {}: they must match",
        reference.cols, reference.rows, cv::typeToString(reference.type()), plane.cols, plane.rows,
        cv::typeToString(plane.type())));
  }
  cv::Mat residual;
  // The box the caller gives may hold only a part of the aircraft: the
  // difference of a resolved silhouette translating sideways is at its
  // ends (a wing tip, the nose, the fin), and a wing seen edge-on moving
  // along its length leaves none. The window grows, its margin doubling on
  // each side the silhouette runs out across, until the silhouette that
  // overlaps the box lies wholly inside it; a silhouette that still runs
  // out of it at kMaxWindowPx is clutter (a cloud edge, the ground), one
  // that runs out across the image's edge is cut by it.
  const int start = std::max(margin_px, std::max(box.width, box.height) / 4);
  int m[4] = {start, start, start, start};  // top, bottom, left, right
  for (;;) {
    const cv::Rect window(box.x - m[2], box.y - m[0], box.width + m[2] + m[3],
                          box.height + m[0] + m[1]);
    unsigned grow = 0;
    auto s = MeasureIn(plane, reference, box, window, sigma, min_area_px, grow, residual);
    if (s || grow == 0 || window.area() >= kMaxWindowPx) return s;
    for (int i = 0; i < 4; ++i)
      if (grow & (1u << i)) m[i] *= 2;
  }
}

}  // namespace deptrack::track
