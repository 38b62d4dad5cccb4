#include "deptrack/fusion/centroid.hpp"

#include <algorithm>
#include <cmath>
#include <utility>

namespace deptrack::fusion {
namespace {

constexpr int kScanLines = 256;

double Cross(const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
}

// Convex hull (Andrew's monotone chain), counter-clockwise, no repeats.
std::vector<Eigen::Vector2d> Hull(std::vector<Eigen::Vector2d> pts) {
  std::sort(pts.begin(), pts.end(), [](const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y());
  });
  if (pts.size() < 3) return pts;
  std::vector<Eigen::Vector2d> h(2 * pts.size());
  size_t k = 0;
  for (size_t i = 0; i < pts.size(); ++i) {
    while (k >= 2 && Cross(h[k - 2], h[k - 1], pts[i]) <= 0) --k;
    h[k++] = pts[i];
  }
  for (size_t i = pts.size() - 1, t = k + 1; i-- > 0;) {
    while (k >= t && Cross(h[k - 2], h[k - 1], pts[i]) <= 0) --k;
    h[k++] = pts[i];
  }
  h.resize(k - 1);
  return h;
}

// The span [x0, x1] of a convex polygon on the line v = y; false when the
// line misses it.
bool Span(const std::vector<Eigen::Vector2d>& poly, double y, double& x0, double& x1) {
  x0 = 1e300;
  x1 = -1e300;
  const size_t n = poly.size();
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d& a = poly[i];
    const Eigen::Vector2d& b = poly[(i + 1) % n];
    if ((a.y() <= y && b.y() >= y) || (b.y() <= y && a.y() >= y)) {
      const double dy = b.y() - a.y();
      const double x = std::abs(dy) < 1e-12 ? std::min(a.x(), b.x())
                                            : a.x() + (y - a.y()) / dy * (b.x() - a.x());
      const double xe = std::abs(dy) < 1e-12 ? std::max(a.x(), b.x()) : x;
      x0 = std::min(x0, x);
      x1 = std::max(x1, xe);
    }
  }
  return x1 > x0;
}

}  // namespace

CentroidModel::CentroidModel(const sim::AircraftType& type)
    : type_(type), parts_(sim::BodyModel(type)) {}

std::optional<Eigen::Vector2d> CentroidModel::OffsetPx(const camera::Camera& camera,
                                                       const Eigen::Vector3d& p,
                                                       const Eigen::Vector3d& v) const {
  const auto ref = camera.Project(p);
  if (!ref) return std::nullopt;
  const Eigen::Matrix3d r = sim::EnuFromBody(v);
  std::vector<std::vector<Eigen::Vector2d>> hulls;
  double ymin = 1e300, ymax = -1e300;
  for (const sim::ConvexPart& part : parts_) {
    std::vector<Eigen::Vector2d> pts;
    pts.reserve(part.vertices_body_m.size());
    for (const Eigen::Vector3d& b : part.vertices_body_m) {
      const auto px = camera.Project(p + r * b);
      if (!px) return std::nullopt;
      pts.push_back(*px);
      ymin = std::min(ymin, px->y());
      ymax = std::max(ymax, px->y());
    }
    std::vector<Eigen::Vector2d> h = Hull(std::move(pts));
    if (h.size() >= 3) hulls.push_back(std::move(h));
  }
  if (hulls.empty() || !(ymax > ymin)) return std::nullopt;
  const double dy = (ymax - ymin) / kScanLines;
  double area = 0.0, mu = 0.0, mv = 0.0;
  std::vector<std::pair<double, double>> spans;
  for (int k = 0; k < kScanLines; ++k) {
    const double y = ymin + (k + 0.5) * dy;
    spans.clear();
    for (const auto& h : hulls) {
      double x0 = 0, x1 = 0;
      if (Span(h, y, x0, x1)) spans.emplace_back(x0, x1);
    }
    if (spans.empty()) continue;
    std::sort(spans.begin(), spans.end());
    // Union of the spans: length and first moment in u.
    double a = spans[0].first, b = spans[0].second;
    auto flush = [&] {
      const double len = b - a;
      area += len;
      mu += len * 0.5 * (a + b);
      mv += len * y;
    };
    for (size_t i = 1; i < spans.size(); ++i) {
      if (spans[i].first <= b) {
        b = std::max(b, spans[i].second);
      } else {
        flush();
        a = spans[i].first;
        b = spans[i].second;
      }
    }
    flush();
  }
  if (!(area > 0)) return std::nullopt;
  return Eigen::Vector2d(mu / area, mv / area) - *ref;
}

}  // namespace deptrack::fusion
