// The frame renderer: background, silhouettes, hard cases, noise.
#include "deptrack/sim/render.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "deptrack/core/error.hpp"

namespace deptrack::sim {
namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;

// A convex polygon in pixels and its vertical extent.
struct Poly {
  std::vector<Eigen::Vector2d> pts;
  double ymin = 0, ymax = 0, xmin = 0, xmax = 0;
};

double Cross(const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
}

// Andrew's monotone chain; counter-clockwise, no repeated points.
std::vector<Eigen::Vector2d> ConvexHull(std::vector<Eigen::Vector2d> p) {
  std::sort(p.begin(), p.end(), [](const auto& a, const auto& b) {
    return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y());
  });
  if (p.size() < 3) return p;
  std::vector<Eigen::Vector2d> h(2 * p.size());
  size_t k = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    while (k >= 2 && Cross(h[k - 2], h[k - 1], p[i]) <= 0) --k;
    h[k++] = p[i];
  }
  for (size_t i = p.size() - 1, t = k + 1; i > 0; --i) {
    while (k >= t && Cross(h[k - 2], h[k - 1], p[i - 1]) <= 0) --k;
    h[k++] = p[i - 1];
  }
  h.resize(k - 1);
  return h;
}

// Sutherland–Hodgman against the half-plane s·(coord axis) <= s·limit.
std::vector<Eigen::Vector2d> ClipHalf(const std::vector<Eigen::Vector2d>& in, int axis,
                                      double limit, bool keep_below) {
  std::vector<Eigen::Vector2d> out;
  if (in.empty()) return out;
  auto inside = [&](const Eigen::Vector2d& q) {
    return keep_below ? q[axis] <= limit : q[axis] >= limit;
  };
  for (size_t i = 0; i < in.size(); ++i) {
    const auto& a = in[i];
    const auto& b = in[(i + 1) % in.size()];
    const bool ia = inside(a), ib = inside(b);
    if (ia) out.push_back(a);
    if (ia != ib) {
      const double w = (limit - a[axis]) / (b[axis] - a[axis]);
      out.push_back(a + w * (b - a));
    }
  }
  return out;
}

std::optional<Poly> ClipToImage(std::vector<Eigen::Vector2d> pts, camera::ImageSize size) {
  pts = ClipHalf(pts, 0, -0.5, false);
  pts = ClipHalf(pts, 0, size.width - 0.5, true);
  pts = ClipHalf(pts, 1, -0.5, false);
  pts = ClipHalf(pts, 1, size.height - 0.5, true);
  if (pts.size() < 3) return std::nullopt;
  Poly p;
  p.ymin = p.xmin = std::numeric_limits<double>::infinity();
  p.ymax = p.xmax = -std::numeric_limits<double>::infinity();
  for (const auto& q : pts) {
    p.ymin = std::min(p.ymin, q.y());
    p.ymax = std::max(p.ymax, q.y());
    p.xmin = std::min(p.xmin, q.x());
    p.xmax = std::max(p.xmax, q.x());
  }
  if (!(p.ymax > p.ymin) || !(p.xmax > p.xmin)) return std::nullopt;
  p.pts = std::move(pts);
  return p;
}

// The span of a convex polygon on the horizontal line at y (half-open in y
// so shared edges are not counted twice).
bool SpanAt(const Poly& p, double y, double& xl, double& xr) {
  if (y < p.ymin || y >= p.ymax) return false;
  xl = std::numeric_limits<double>::infinity();
  xr = -xl;
  const size_t n = p.pts.size();
  for (size_t i = 0; i < n; ++i) {
    const auto& a = p.pts[i];
    const auto& b = p.pts[(i + 1) % n];
    if ((a.y() <= y && b.y() > y) || (b.y() <= y && a.y() > y)) {
      const double x = a.x() + (y - a.y()) * (b.x() - a.x()) / (b.y() - a.y());
      xl = std::min(xl, x);
      xr = std::max(xr, x);
    }
  }
  return xr > xl;
}

using Span = std::pair<double, double>;

// Union of the polygons' spans on line y, sorted and merged.
void UnionSpans(const std::vector<Poly>& polys, double y, std::vector<Span>& out) {
  out.clear();
  double a = 0, b = 0;
  for (const auto& p : polys)
    if (SpanAt(p, y, a, b)) out.emplace_back(a, b);
  std::sort(out.begin(), out.end());
  size_t k = 0;
  for (size_t i = 0; i < out.size(); ++i) {
    if (k > 0 && out[i].first <= out[k - 1].second)
      out[k - 1].second = std::max(out[k - 1].second, out[i].second);
    else
      out[k++] = out[i];
  }
  out.resize(k);
}

// `spans` minus `cut` (both sorted, disjoint).
void SubtractSpans(const std::vector<Span>& spans, const std::vector<Span>& cut,
                   std::vector<Span>& out) {
  out.clear();
  for (auto [a, b] : spans) {
    for (const auto& [ca, cb] : cut) {
      if (cb <= a || ca >= b) continue;
      if (ca > a) out.emplace_back(a, ca);
      a = std::max(a, cb);
      if (a >= b) break;
    }
    if (a < b) out.emplace_back(a, b);
  }
}

// Coverage (0..1 per pixel) of a union of convex polygons inside a box of
// the image, and the exact moments of what is covered (minus `occluders`).
struct Coverage {
  int x0 = 0, y0 = 0, w = 0, h = 0;
  std::vector<float> cov;  // row-major w × h
  double area = 0, mx = 0, my = 0;
  double unoccluded_area = 0;
  bool empty() const { return w <= 0 || h <= 0; }
};

Coverage Rasterize(const std::vector<Poly>& polys, const std::vector<Poly>& occluders,
                   camera::ImageSize size, int subsamples) {
  Coverage c;
  if (polys.empty()) return c;
  double xmin = 1e300, xmax = -1e300, ymin = 1e300, ymax = -1e300;
  for (const auto& p : polys) {
    xmin = std::min(xmin, p.xmin);
    xmax = std::max(xmax, p.xmax);
    ymin = std::min(ymin, p.ymin);
    ymax = std::max(ymax, p.ymax);
  }
  // Pixel i covers [i − 0.5, i + 0.5).
  c.x0 = std::clamp(static_cast<int>(std::floor(xmin + 0.5)), 0, size.width - 1);
  const int x1 = std::clamp(static_cast<int>(std::floor(xmax + 0.5)), 0, size.width - 1);
  c.y0 = std::clamp(static_cast<int>(std::floor(ymin + 0.5)), 0, size.height - 1);
  const int y1 = std::clamp(static_cast<int>(std::floor(ymax + 0.5)), 0, size.height - 1);
  c.w = x1 - c.x0 + 1;
  c.h = y1 - c.y0 + 1;
  c.cov.assign(static_cast<size_t>(c.w) * c.h, 0.0f);
  const double dy = 1.0 / subsamples;
  const float wgt = static_cast<float>(dy);
  std::vector<Span> all, cut, vis;
  for (int r = c.y0; r <= y1; ++r) {
    float* row = c.cov.data() + static_cast<size_t>(r - c.y0) * c.w;
    for (int k = 0; k < subsamples; ++k) {
      const double y = r - 0.5 + (k + 0.5) * dy;
      UnionSpans(polys, y, all);
      if (all.empty()) continue;
      for (const auto& [a, b] : all) c.unoccluded_area += (b - a) * dy;
      const std::vector<Span>* spans = &all;
      if (!occluders.empty()) {
        UnionSpans(occluders, y, cut);
        if (!cut.empty()) {
          SubtractSpans(all, cut, vis);
          spans = &vis;
        }
      }
      for (const auto& [a, b] : *spans) {
        const double len = b - a;
        c.area += len * dy;
        c.mx += 0.5 * (a + b) * len * dy;
        c.my += y * len * dy;
        // Exact horizontal coverage of [a, b) over the pixels it touches.
        const int ia = std::clamp(static_cast<int>(std::floor(a + 0.5)), c.x0, x1);
        const int ib = std::clamp(static_cast<int>(std::floor(b + 0.5)), c.x0, x1);
        if (ia == ib) {
          row[ia - c.x0] += static_cast<float>(len) * wgt;
          continue;
        }
        row[ia - c.x0] += static_cast<float>(ia + 0.5 - a) * wgt;
        for (int i = ia + 1; i < ib; ++i) row[i - c.x0] += wgt;
        row[ib - c.x0] += static_cast<float>(b - (ib - 0.5)) * wgt;
      }
    }
  }
  return c;
}

// Blends a colour that runs from `top` at the coverage's first row to
// `bottom` at its last.
void BlendShaded(cv::Mat& img, const Coverage& c, const cv::Vec3b& top, const cv::Vec3b& bottom) {
  for (int r = 0; r < c.h; ++r) {
    const float w = c.h > 1 ? static_cast<float>(r) / static_cast<float>(c.h - 1) : 1.0f;
    float colour[3];
    for (int ch = 0; ch < 3; ++ch)
      colour[ch] = static_cast<float>(top[ch]) + w * (static_cast<float>(bottom[ch]) - top[ch]);
    auto* px = img.ptr<cv::Vec3b>(c.y0 + r) + c.x0;
    const float* a = c.cov.data() + static_cast<size_t>(r) * c.w;
    for (int i = 0; i < c.w; ++i) {
      const float alpha = std::min(a[i], 1.0f);
      if (alpha <= 0.0f) continue;
      for (int ch = 0; ch < 3; ++ch) {
        const float v = px[i][ch] + alpha * (colour[ch] - px[i][ch]);
        px[i][ch] = static_cast<uchar>(std::lround(v));
      }
    }
  }
}

// Blends `colour` into the image with the coverage as alpha.
void Blend(cv::Mat& img, const Coverage& c, const cv::Vec3b& colour) {
  BlendShaded(img, c, colour, colour);
}

std::vector<Eigen::Vector2d> Disc(const Eigen::Vector2d& c, double rx, double ry, int n) {
  std::vector<Eigen::Vector2d> pts;
  for (int k = 0; k < n; ++k) {
    const double phi = 2.0 * std::numbers::pi * k / n;
    pts.emplace_back(c.x() + rx * std::cos(phi), c.y() + ry * std::sin(phi));
  }
  return pts;
}

}  // namespace

std::string RenderOptions::Validate() const {
  if (!(noise_sigma_gray >= 0 && noise_sigma_gray < 100))
    return "noise_sigma_gray must be in [0, 100)";
  if (subsamples < 1 || subsamples > 64) return "subsamples must be in 1..64";
  if (!(max_range_m > 0 && max_range_m <= 1e6)) return "max_range_m must be in (0, 1e6] m";
  if (!(std::abs(horizon_elevation_deg) <= 45))
    return "horizon_elevation_deg must be within ±45 degrees";
  if (clouds && (cloud_count < 0 || cloud_count > 1000 || !(std::abs(cloud_drift_px_s) < 1000) ||
                 !(cloud_contrast_gray >= 0 && cloud_contrast_gray <= 255)))
    return "cloud_count must be in 0..1000, |cloud_drift_px_s| < 1000 and cloud_contrast_gray in "
           "[0, 255]";
  if (illumination_step && (!(illumination_gain > 0 && illumination_gain < 10) ||
                            !std::isfinite(illumination_step_time_s)))
    return "illumination_gain must be in (0, 10) and illumination_step_time_s finite";
  if (bird_count < 0 || bird_count > 1000) return "bird_count must be in 0..1000";
  if (bird_count > 0 && !(bird_speed_px_s > 0 && bird_speed_px_s <= 1e5))
    return "bird_speed_px_s must be in (0, 1e5]";
  if (!(shake_sigma_px >= 0 && shake_sigma_px < 50)) return "shake_sigma_px must be in [0, 50)";
  if (!(row_noise_sigma_gray >= 0 && row_noise_sigma_gray < 50))
    return "row_noise_sigma_gray must be in [0, 50)";
  if (!(fixed_pattern_sigma_gray >= 0 && fixed_pattern_sigma_gray < 50))
    return "fixed_pattern_sigma_gray must be in [0, 50)";
  if (!(gain_flicker_sigma >= 0 && gain_flicker_sigma < 0.5))
    return "gain_flicker_sigma must be in [0, 0.5)";
  if (!occluder_px.empty() && occluder_px.size() < 3)
    return "occluder_px needs at least 3 vertices";
  for (size_t i = 1; i < second_track.size(); ++i)
    if (second_track[i].t <= second_track[i - 1].t) return "second_track times must be increasing";
  return "";
}

SceneRenderer::SceneRenderer(const camera::Camera& camera, camera::ImageSize size,
                             RenderOptions options)
    : camera_(camera), size_(size), o_(std::move(options)) {
  if (const auto msg = o_.Validate(); !msg.empty()) throw ConfigError("render: " + msg);
  if (size_.width < 2 || size_.height < 2 || size_.width > 16384 || size_.height > 16384)
    throw ConfigError(
        fmt::format("render: image size {}x{} is not usable", size_.width, size_.height));
  if (o_.second_aircraft.name.empty()) o_.second_aircraft = AircraftByName("737");
  second_body_ = BodyModel(o_.second_aircraft);
  const int W = size_.width, H = size_.height;
  // Elevation of a pixel's ray, as a plane in (u, v): exact for a pinhole
  // to first order over the narrow fields of view used here.
  auto elev = [&](double u, double v) {
    const auto ray = camera_.BackProject({u, v});
    return std::asin(std::clamp(ray.direction_enu.z(), -1.0, 1.0)) * kRadToDeg;
  };
  const double e00 = elev(0, 0), e10 = elev(W - 1, 0), e01 = elev(0, H - 1);
  elevation_plane_ = {e00, (e10 - e00) / (W - 1), (e01 - e00) / (H - 1)};
  const double deg_per_row = std::max(std::abs(elevation_plane_[2]), 1e-9);

  std::mt19937_64 rng(o_.scene_seed);
  // Grass: fine speckle plus coarse patches, static for the video.
  cv::Mat fine(H, W, CV_32FC1), coarse(H, W, CV_32FC1);
  cv::RNG cvrng(rng());
  cvrng.fill(fine, cv::RNG::NORMAL, 0.0, 10.0);
  cvrng.fill(coarse, cv::RNG::NORMAL, 0.0, 60.0);
  cv::GaussianBlur(fine, fine, cv::Size(0, 0), 0.8);
  cv::GaussianBlur(coarse, coarse, cv::Size(0, 0), 6.0);
  background_.create(H, W, CV_8UC3);
  sky_mask_.create(H, W, CV_32FC1);
  for (int v = 0; v < H; ++v) {
    auto* px = background_.ptr<cv::Vec3b>(v);
    float* mask = sky_mask_.ptr<float>(v);
    const float* f = fine.ptr<float>(v);
    const float* g = coarse.ptr<float>(v);
    for (int u = 0; u < W; ++u) {
      const double e = elevation_plane_[0] + elevation_plane_[1] * u + elevation_plane_[2] * v;
      const double above = e - o_.horizon_elevation_deg;
      // Sky brightens toward the horizon; the bluer sky is approached ~10° up.
      const double w_high = 1.0 - std::exp(-std::max(above, 0.0) / 10.0);
      // Fraction of the pixel below the ground line (anti-aliased horizon).
      const double ground = std::clamp(0.5 - above / deg_per_row, 0.0, 1.0);
      mask[u] = static_cast<float>(1.0 - ground);
      for (int ch = 0; ch < 3; ++ch) {
        const double sky =
            o_.sky_horizon_bgr[ch] +
            w_high * (static_cast<double>(o_.sky_high_bgr[ch]) - o_.sky_horizon_bgr[ch]);
        const double grass = o_.ground_bgr[ch] * (1.0 + 0.01 * g[u]) + f[u];
        px[u][ch] = cv::saturate_cast<uchar>(sky + ground * (grass - sky));
      }
    }
  }
  if (o_.clouds) {
    // Periodic in x over twice the image width so a drifting window wraps.
    const int CW = 2 * W;
    cloud_field_ = cv::Mat::zeros(H, CW, CV_32FC1);
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    for (int k = 0; k < o_.cloud_count; ++k) {
      const double cx = unit(rng) * CW, cy = unit(rng) * H;
      const double sx = 25.0 + 60.0 * unit(rng), sy = sx * (0.4 + 0.4 * unit(rng));
      // Mostly bright (lit cloud edges), some dark (cloud shadow/base).
      const double amp =
          o_.cloud_contrast_gray * (unit(rng) < 0.7 ? 1.0 : -1.0) * (0.5 + 0.5 * unit(rng));
      const int y_lo = std::max(0, static_cast<int>(cy - 3 * sy)),
                y_hi = std::min(H - 1, static_cast<int>(cy + 3 * sy));
      for (int v = y_lo; v <= y_hi; ++v) {
        float* row = cloud_field_.ptr<float>(v);
        const double ry = (v - cy) / sy;
        for (int du = -static_cast<int>(3 * sx); du <= static_cast<int>(3 * sx); ++du) {
          const int u = ((static_cast<int>(cx) + du) % CW + CW) % CW;
          const double rx = du / sx;
          row[u] += static_cast<float>(amp * std::exp(-0.5 * (rx * rx + ry * ry)));
        }
      }
    }
  }
  if (o_.noise_sigma_gray > 0) {
    noise_table_.create(1, W * H * 3 + (1 << 17), CV_16SC1);
    cv::RNG noise_rng(rng());
    noise_rng.fill(noise_table_, cv::RNG::NORMAL, 0.0, o_.noise_sigma_gray);
  }
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int k = 0; k < o_.bird_count; ++k) {
    Bird b;
    b.y0_px = (0.1 + 0.8 * unit(rng)) * H;
    b.speed_px_s = o_.bird_speed_px_s * (0.6 + 0.8 * unit(rng)) * (unit(rng) < 0.5 ? -1.0 : 1.0);
    b.slope = 0.4 * (unit(rng) - 0.5);
    b.radius_px = 1.0 + unit(rng);           // 2–4 px across
    b.period_px = W + 40.0 + W * unit(rng);  // a gap between crossings
    b.phase_px = unit(rng) * b.period_px;
    birds_.push_back(b);
  }
  if (o_.fixed_pattern_sigma_gray > 0) {
    // Its own generator, so that the scenes without it stay as they were.
    cv::RNG pattern_rng(o_.scene_seed * 7919 + 13);
    cv::Mat pattern(H, W, CV_32FC3);
    pattern_rng.fill(pattern, cv::RNG::NORMAL, 0.0, o_.fixed_pattern_sigma_gray);
    cv::Mat bg;
    background_.convertTo(bg, CV_32FC3);
    bg += pattern;
    bg.convertTo(background_, CV_8UC3);
  }
}

double SceneRenderer::HorizonRow(double u_px) const {
  const double c = elevation_plane_[2];
  if (std::abs(c) < 1e-12) return std::numeric_limits<double>::quiet_NaN();
  return (o_.horizon_elevation_deg - elevation_plane_[0] - elevation_plane_[1] * u_px) / c;
}

namespace {

// The projected parts of an aircraft, clipped to the image. Parts with a
// vertex behind the camera or far off the optical axis (where a distortion
// polynomial is meaningless) are left out: that happens only when the
// aircraft is beside or behind the camera, outside the field of view.
std::vector<Poly> ProjectAircraft(const camera::Camera& camera, camera::ImageSize size,
                                  const std::vector<ConvexPart>& body, const AircraftPose& pose,
                                  const Eigen::Vector3d& axis_enu,
                                  std::optional<Eigen::Vector2d>* reference_px,
                                  bool* cut_by_edge = nullptr) {
  std::vector<Poly> polys;
  if (cut_by_edge) *cut_by_edge = false;
  const Eigen::Matrix3d r = EnuFromBody(pose.v_enu_mps, pose.forward_hint_enu);
  const Eigen::Vector3d c = camera.Center();
  auto usable = [&](const Eigen::Vector3d& p) {
    const Eigen::Vector3d d = p - c;
    return d.dot(axis_enu) > 0.7 * d.norm();  // within ~45° of the axis
  };
  if (reference_px) {
    *reference_px = std::nullopt;
    if (usable(pose.p_enu_m)) *reference_px = camera.Project(pose.p_enu_m);
  }
  std::vector<Eigen::Vector2d> pts;
  for (const auto& part : body) {
    pts.clear();
    bool ok = true;
    for (const auto& v : part.vertices_body_m) {
      const Eigen::Vector3d p = pose.p_enu_m + r * v;
      const auto px = usable(p) ? camera.Project(p) : std::nullopt;
      if (!px) {
        ok = false;
        break;
      }
      if (cut_by_edge && !size.Contains(*px)) *cut_by_edge = true;
      pts.push_back(*px);
    }
    if (!ok) {
      if (cut_by_edge) *cut_by_edge = true;
      continue;
    }
    if (auto poly = ClipToImage(ConvexHull(pts), size)) polys.push_back(std::move(*poly));
  }
  return polys;
}

}  // namespace

RenderedFrame SceneRenderer::Render(const SceneState& state, std::mt19937_64& rng) const {
  RenderedFrame out;
  cv::Mat img = background_.clone();
  const int W = size_.width, H = size_.height;
  const double t_s = state.video_time_s;
  if (o_.clouds) {
    const int CW = cloud_field_.cols;
    const double off = std::fmod(std::fmod(o_.cloud_drift_px_s * t_s, CW) + CW, CW);
    const int i0 = static_cast<int>(std::floor(off));
    const float f = static_cast<float>(off - i0);
    for (int v = 0; v < H; ++v) {
      const float* field = cloud_field_.ptr<float>(v);
      const float* mask = sky_mask_.ptr<float>(v);
      auto* px = img.ptr<cv::Vec3b>(v);
      for (int u = 0; u < W; ++u) {
        // The field moves right at the drift rate: sample it at u − offset.
        const int a = ((u - i0) % CW + CW) % CW;
        const int b = (a - 1 + CW) % CW;
        const float d = mask[u] * ((1.0f - f) * field[a] + f * field[b]);
        for (int ch = 0; ch < 3; ++ch) px[u][ch] = cv::saturate_cast<uchar>(px[u][ch] + d);
      }
    }
  }
  const Eigen::Vector3d axis = camera_.BackProject({0.5 * (W - 1), 0.5 * (H - 1)}).direction_enu;
  std::vector<Poly> occluders;
  if (!o_.occluder_px.empty()) {
    if (auto p = ClipToImage(ConvexHull(o_.occluder_px), size_)) occluders.push_back(*p);
  }
  // The second aircraft, drawn but not in the truth.
  if (!o_.second_track.empty() && state.t >= o_.second_track.front().t &&
      state.t <= o_.second_track.back().t) {
    const StateEnu s = InterpolateState(o_.second_track, state.t);
    AircraftPose pose{s.p_enu_m, s.v_enu_mps, Eigen::Vector3d::UnitY()};
    if ((s.p_enu_m - camera_.Center()).norm() < o_.max_range_m) {
      const auto polys = ProjectAircraft(camera_, size_, second_body_, pose, axis, nullptr);
      const Coverage c = Rasterize(polys, occluders, size_, o_.subsamples);
      if (!c.empty()) Blend(img, c, o_.aircraft_bgr);
      if (c.area > 1e-9) {
        out.truth.second_visible = true;
        out.truth.second_centroid_px = {c.mx / c.area, c.my / c.area};
      }
    }
  }
  if (state.pose) {
    const auto& pose = *state.pose;
    out.truth.range_m = (pose.p_enu_m - camera_.Center()).norm();
    if (out.truth.range_m < o_.max_range_m) {
      const auto body = BodyModel(state.aircraft);
      bool cut = false;
      const auto polys =
          ProjectAircraft(camera_, size_, body, pose, axis, &out.truth.reference_px, &cut);
      const Coverage c = Rasterize(polys, occluders, size_, o_.subsamples);
      if (!c.empty()) {
        if (o_.aircraft_top_bgr)
          BlendShaded(img, c, *o_.aircraft_top_bgr, o_.aircraft_bgr);
        else
          Blend(img, c, o_.aircraft_bgr);
      }
      out.truth.unoccluded_area_px = c.unoccluded_area;
      out.truth.area_px = c.area;
      out.truth.whole = !cut && c.area >= 0.999 * c.unoccluded_area;
      if (c.area > 1e-9) {
        out.truth.visible = true;
        out.truth.centroid_px = {c.mx / c.area, c.my / c.area};
      }
    }
  }
  if (!birds_.empty()) {
    std::vector<Poly> bird_polys;
    for (const auto& b : birds_) {
      const double s =
          std::fmod(std::fmod(b.phase_px + std::abs(b.speed_px_s) * t_s, b.period_px) + b.period_px,
                    b.period_px) -
          20.0;
      const double x = b.speed_px_s > 0 ? s : W - 1 - s;
      const Eigen::Vector2d centre(x, b.y0_px + b.slope * s);
      if (auto p = ClipToImage(Disc(centre, b.radius_px * 1.3, b.radius_px * 0.8, 8), size_))
        bird_polys.push_back(*p);
    }
    for (const auto& p : bird_polys)
      Blend(img, Rasterize({p}, {}, size_, 4), cv::Vec3b(58, 60, 62));
  }
  if (!occluders.empty()) Blend(img, Rasterize(occluders, {}, size_, 4), o_.occluder_bgr);
  if (o_.illumination_step && t_s >= o_.illumination_step_time_s)
    img.convertTo(img, -1, o_.illumination_gain);
  if (o_.shake_sigma_px > 0) {
    std::normal_distribution<double> shake(0.0, o_.shake_sigma_px);
    const double dx = shake(rng), dy = shake(rng);
    const cv::Matx23d m(1, 0, dx, 0, 1, dy);
    cv::Mat moved;
    cv::warpAffine(img, moved, m, img.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT101);
    img = moved;
    out.truth.shake_px = {dx, dy};
    if (out.truth.visible) out.truth.centroid_px += out.truth.shake_px;
    if (out.truth.reference_px) *out.truth.reference_px += out.truth.shake_px;
    if (out.truth.second_visible) out.truth.second_centroid_px += out.truth.shake_px;
  }
  if (o_.noise_sigma_gray > 0) {
    // A window of the noise table at a random offset: independent of the
    // previous frame's pixel for pixel, for a tenth of the cost of drawing
    // 3·W·H normals per frame.
    const size_t n = static_cast<size_t>(W) * H * 3;
    std::uniform_int_distribution<size_t> pick(0, noise_table_.total() - n);
    const cv::Mat window(H, W, CV_16SC3,
                         const_cast<std::int16_t*>(noise_table_.ptr<std::int16_t>()) + pick(rng));
    cv::add(img, window, img, cv::noArray(), CV_8UC3);
  }
  if (o_.row_noise_sigma_gray > 0 || o_.gain_flicker_sigma > 0) {
    // Drawn after everything else, so that scenes without them stay as
    // they were. Offsets per row (all channels), then one gain per frame.
    std::normal_distribution<double> n01(0.0, 1.0);
    cv::Mat f;
    img.convertTo(f, CV_32FC3,
                  o_.gain_flicker_sigma > 0 ? 1.0 + o_.gain_flicker_sigma * n01(rng) : 1.0);
    if (o_.row_noise_sigma_gray > 0) {
      for (int v = 0; v < H; ++v) {
        const float d = static_cast<float>(o_.row_noise_sigma_gray * n01(rng));
        f.row(v) += cv::Scalar(d, d, d);
      }
    }
    f.convertTo(img, CV_8UC3);
  }
  out.image = img;
  return out;
}

RenderedFrame RenderFrame(const camera::Camera& camera, camera::ImageSize size,
                          const SceneState& state, const RenderOptions& options,
                          std::mt19937_64& rng) {
  const SceneRenderer renderer(camera, size, options);
  return renderer.Render(state, rng);
}

}  // namespace deptrack::sim
