// The silhouette measurement of a detected aircraft in a single frame
// (see TrackerOptions::silhouette).
#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "deptrack/track/tracker.hpp"

namespace deptrack::track {

namespace {

// One attempt in the window box ± margin; `clipped` tells whether the
// silhouette reached the window's border (a bigger window may hold it).
std::optional<Silhouette> MeasureIn(const cv::Mat& plane, const io::PixelBox& box, int margin_px,
                                    double sigma, double min_area_px, bool& clipped) {
  clipped = false;
  cv::Rect r(box.x - margin_px, box.y - margin_px, box.width + 2 * margin_px,
             box.height + 2 * margin_px);
  r &= cv::Rect(0, 0, plane.cols, plane.rows);
  if (r.width < 8 || r.height < 8) return std::nullopt;
  const cv::Mat roi = plane(r);
  constexpr int kRing = 2;  // border ring width, pixels

  // Background plane a + b x + c y from the border ring (coordinates local
  // and scaled to the window for conditioning).
  const double sx = 1.0 / r.width, sy = 1.0 / r.height;
  // Visits the border ring only: whole rows at the top and bottom, kRing
  // pixels at each end of the rows between.
  auto for_border = [&](auto&& f) {
    for (int y = 0; y < r.height; ++y) {
      const auto* row = roi.ptr<std::uint8_t>(y);
      if (y < kRing || y >= r.height - kRing) {
        for (int x = 0; x < r.width; ++x) f(x, y, row[x]);
      } else {
        for (int x = 0; x < kRing; ++x) f(x, y, row[x]);
        for (int x = r.width - kRing; x < r.width; ++x) f(x, y, row[x]);
      }
    }
  };
  Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
  Eigen::Vector3d atb = Eigen::Vector3d::Zero();
  for_border([&](int x, int y, std::uint8_t v) {
    const Eigen::Vector3d phi(1.0, x * sx, y * sy);
    ata += phi * phi.transpose();
    atb += phi * v;
  });
  const Eigen::Vector3d c = ata.ldlt().solve(atb);
  auto background = [&](int x, int y) { return c[0] + c[1] * x * sx + c[2] * y * sy; };
  std::vector<double> border_residual;
  border_residual.reserve(static_cast<size_t>(2 * kRing * (r.width + r.height)));
  for_border([&](int x, int y, std::uint8_t v) {
    border_residual.push_back(std::abs(v - background(x, y)));
  });
  auto mid = border_residual.begin() + static_cast<std::ptrdiff_t>(border_residual.size() / 2);
  std::nth_element(border_residual.begin(), mid, border_residual.end());
  const double noise = std::max(1.0, 1.4826 * *mid);  // MAD → σ; at least 1 grey level
  const double threshold = sigma * noise;

  // Departure from the background; the silhouette's polarity is that of the
  // larger total departure beyond the threshold (dark against sky, usually).
  cv::Mat dep(r.size(), CV_32F);
  double dark = 0, bright = 0;
  for (int y = 0; y < r.height; ++y) {
    const auto* row = roi.ptr<std::uint8_t>(y);
    auto* out = dep.ptr<float>(y);
    for (int x = 0; x < r.width; ++x) {
      const double d = row[x] - background(x, y);
      out[x] = static_cast<float>(d);
      if (d < -threshold) dark -= d;
      if (d > threshold) bright += d;
    }
  }
  const float sign = dark >= bright ? -1.0F : 1.0F;
  cv::Mat mask = (dep * sign) > threshold;
  // Isolated noise pixels beyond the threshold are not the aircraft: keep
  // connected parts of at least kMinPart pixels.
  constexpr int kMinPart = 3;
  {
    cv::Mat labels, stats, centroids;
    const int n = cv::connectedComponentsWithStats(mask, labels, stats, centroids, 8, CV_32S);
    std::vector<std::uint8_t> keep(static_cast<size_t>(n), 0);
    // ... and only parts that overlap the box the caller gave: something
    // else in the window (a bird passing) is not the aircraft.
    const cv::Rect inner(box.x - r.x, box.y - r.y, box.width, box.height);
    for (int i = 1; i < n; ++i) {
      const cv::Rect part(stats.at<int>(i, cv::CC_STAT_LEFT), stats.at<int>(i, cv::CC_STAT_TOP),
                          stats.at<int>(i, cv::CC_STAT_WIDTH),
                          stats.at<int>(i, cv::CC_STAT_HEIGHT));
      keep[static_cast<size_t>(i)] =
          stats.at<int>(i, cv::CC_STAT_AREA) >= kMinPart && (part & inner).area() > 0;
    }
    for (int y = 0; y < r.height; ++y) {
      const auto* l = labels.ptr<int>(y);
      auto* m = mask.ptr<std::uint8_t>(y);
      for (int x = 0; x < r.width; ++x) m[x] = keep[static_cast<size_t>(l[x])] ? 255 : 0;
    }
  }
  int on_edge = 0;
  for (int y = 0; y < r.height; ++y) {
    const auto* m = mask.ptr<std::uint8_t>(y);
    if (y < kRing || y >= r.height - kRing) {
      for (int x = 0; x < r.width; ++x) on_edge += m[x] != 0;
    } else {
      for (int x = 0; x < kRing; ++x) on_edge += m[x] != 0;
      for (int x = r.width - kRing; x < r.width; ++x) on_edge += m[x] != 0;
    }
  }
  if (on_edge > 3) {  // the silhouette runs out of the window
    clipped = true;
    return std::nullopt;
  }
  // The anti-aliased rim is below the threshold: include one pixel around.
  cv::dilate(mask, mask, cv::Mat::ones(3, 3, CV_8U));

  double sw = 0, swx = 0, swy = 0;
  std::vector<float> strong;
  int x0 = r.width, y0 = r.height, x1 = -1, y1 = -1;
  for (int y = 0; y < r.height; ++y) {
    const auto* m = mask.ptr<std::uint8_t>(y);
    const auto* d = dep.ptr<float>(y);
    for (int x = 0; x < r.width; ++x) {
      if (!m[x]) continue;
      const double w = std::max(0.0F, sign * d[x]);
      sw += w;
      swx += w * x;
      swy += w * y;
      if (sign * d[x] > threshold) {
        strong.push_back(sign * d[x]);
        x0 = std::min(x0, x);
        y0 = std::min(y0, y);
        x1 = std::max(x1, x);
        y1 = std::max(y1, y);
      }
    }
  }
  if (strong.empty() || sw <= 0) return std::nullopt;
  auto p95 = strong.begin() + static_cast<std::ptrdiff_t>(0.95 * (strong.size() - 1));
  std::nth_element(strong.begin(), p95, strong.end());
  Silhouette s;
  s.area_px = sw / std::max<double>(*p95, threshold);
  if (s.area_px < min_area_px) return std::nullopt;
  s.px = {r.x + swx / sw, r.y + swy / sw};
  s.bbox = {r.x + x0, r.y + y0, x1 - x0 + 1, y1 - y0 + 1};
  return s;
}

}  // namespace

std::optional<Silhouette> MeasureSilhouette(const cv::Mat& plane, const io::PixelBox& box,
                                            int margin_px, double sigma, double min_area_px) {
  // The difference blob's box can miss thin parts (a wing seen edge-on
  // moving along its length leaves no difference): scale the margin with
  // the blob, and grow the window twice if the silhouette still reaches its
  // border. Beyond that it is clutter (a cloud edge, the ground).
  int margin = std::max(margin_px, std::max(box.width, box.height) / 4);
  for (int attempt = 0; attempt < 3; ++attempt, margin *= 2) {
    bool clipped = false;
    auto s = MeasureIn(plane, box, margin, sigma, min_area_px, clipped);
    if (s || !clipped) return s;
  }
  return std::nullopt;
}

}  // namespace deptrack::track
