#include "deptrack/triangulate/sync.hpp"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

#include "core/numeric.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/triangulate/triangulate.hpp"

namespace deptrack::triangulate {
namespace {

// A pair's χ² counts at most this much (4σ): a mismatched detection must
// not pull the minimum.
constexpr double kMaxPairChi2 = 16.0;

struct Scan {
  const camera::Camera& a;
  const std::vector<SyncSample>& sa;
  const camera::Camera& b;
  const std::vector<SyncSample>& sb;  // sorted by t
  TimeNs max_gap;

  // Camera b's first sample at or after its stamp t.
  std::vector<SyncSample>::const_iterator From(TimeNs t) const {
    return std::lower_bound(sb.begin(), sb.end(), t,
                            [](const SyncSample& s, TimeNs v) { return s.t < v; });
  }
  // Camera b's pixel and σ at its stamp t (interpolated), or false.
  bool At(TimeNs t, Eigen::Vector2d& px, double& sigma) const {
    const auto it = From(t);
    if (it == sb.end() || it == sb.begin()) return false;
    const auto prev = it - 1;
    if (it->t - prev->t > max_gap) return false;
    const double f = static_cast<double>(t - prev->t) / static_cast<double>(it->t - prev->t);
    px = prev->px + f * (it->px - prev->px);
    // The interpolated pixel's own noise: the χ² is then alike at every
    // offset (a σ taken as the samples' would make the offsets that fall
    // between two frames look better than those on one).
    sigma = std::hypot((1 - f) * prev->sigma_px, f * it->sigma_px);
    return true;
  }
  // Whether a's sample i has a bracket in b at offset d.
  bool Usable(std::size_t i, double d) const {
    Eigen::Vector2d px;
    double sigma = 0;
    return At(sa[i].t - FromSeconds(d), px, sigma);
  }
  // The reprojection χ² of a's sample i triangulated with b's pixel px
  // (σ sigma), or nothing where the pair does not triangulate.
  std::optional<double> PairChi2(std::size_t i, const Eigen::Vector2d& px, double sigma) const {
    const std::vector<View> views = {{&a, sa[i].px, sa[i].sigma_px, "a"}, {&b, px, sigma, "b"}};
    const Estimate e = Triangulate(views, Method::kOptimal);
    if (e.status == Status::kBehindCamera || e.status == Status::kDegenerate ||
        e.residuals_px.size() != 2)
      return std::nullopt;
    return e.residuals_px[0].squaredNorm() / (sa[i].sigma_px * sa[i].sigma_px) +
           e.residuals_px[1].squaredNorm() / (sigma * sigma);
  }
  // The truncated χ² sum over the pairs `use` at offset d, and how many
  // triangulated.
  std::pair<double, int> Cost(const std::vector<std::size_t>& use, double d) const {
    double sum = 0;
    int n = 0;
    for (const std::size_t i : use) {
      Eigen::Vector2d px;
      double sigma = 0;
      if (!At(sa[i].t - FromSeconds(d), px, sigma)) continue;
      if (const auto chi2 = PairChi2(i, px, sigma)) {
        sum += std::min(*chi2, kMaxPairChi2);
        ++n;
      }
    }
    return {sum, n};
  }
  // d(truncated χ²)/dd of a's sample i at offset d, 1/s, or nothing.
  std::optional<double> Score(std::size_t i, double d) const {
    constexpr double kH = 0.002;  // s
    double c[2];
    for (int k = 0; k < 2; ++k) {
      Eigen::Vector2d px;
      double sigma = 0;
      if (!At(sa[i].t - FromSeconds(d + (k == 0 ? kH : -kH)), px, sigma)) return std::nullopt;
      const auto chi2 = PairChi2(i, px, sigma);
      if (!chi2) return std::nullopt;
      c[k] = std::min(*chi2, kMaxPairChi2);
    }
    return (c[0] - c[1]) / (2 * kH);
  }
  // Camera b's image velocity at its stamp t, px/s: a line fitted to its
  // samples within ±half_s (the noise of two neighbours' difference would
  // be velocity enough to make a parked aircraft look informative).
  Eigen::Vector2d Velocity(TimeNs t, double half_s) const {
    double sw = 0, sx = 0, sxx = 0;
    Eigen::Vector2d sy = Eigen::Vector2d::Zero(), sxy = Eigen::Vector2d::Zero();
    const TimeNs until = t + FromSeconds(half_s);
    for (auto it = From(t - FromSeconds(half_s)); it != sb.end() && it->t <= until; ++it) {
      const SyncSample& s = *it;
      const double x = ToSeconds(s.t - t);
      const double w = 1.0 / (s.sigma_px * s.sigma_px);
      sw += w;
      sx += w * x;
      sxx += w * x * x;
      sy += w * s.px;
      sxy += w * x * s.px;
    }
    const double den = sw * sxx - sx * sx;
    if (sw <= 0 || den <= 0) return Eigen::Vector2d::Zero();
    return (sw * sxy - sx * sy) / den;
  }
  // What the pairs say of the offset: Σ d²χ²/dd² at offset d, each pair's
  // from b's pixel moved along its smoothed image motion (χ² is quadratic
  // in the pixel, so this is 2 (∂r/∂d)ᵀ(∂r/∂d) whatever the noise).
  double Curvature(const std::vector<std::size_t>& use, double d, double half_s) const {
    constexpr double kH = 0.005;  // s
    double sum = 0;
    for (const std::size_t i : use) {
      const TimeNs tb = sa[i].t - FromSeconds(d);
      Eigen::Vector2d px;
      double sigma = 0;
      if (!At(tb, px, sigma)) continue;
      const Eigen::Vector2d step = Velocity(tb, half_s) * kH;
      const auto c0 = PairChi2(i, px, sigma);
      const auto cp = PairChi2(i, px - step, sigma);  // a later offset: an earlier b pixel
      const auto cm = PairChi2(i, px + step, sigma);
      if (c0 && cp && cm) sum += (*cp - 2 * *c0 + *cm) / (kH * kH);
    }
    return sum;
  }
};

}  // namespace

std::string SyncOptions::Validate() const {
  if (!PositiveFinite(range_s) || range_s > 10) return "range_s must be in (0, 10] s";
  if (!PositiveFinite(step_s) || step_s > range_s) return "step_s must be in (0, range_s] s";
  if (!PositiveFinite(max_gap_s)) return "max_gap_s must be > 0 s";
  if (min_pairs < 3) return "min_pairs must be >= 3";
  if (!PositiveFinite(max_sigma_s)) return "max_sigma_s must be > 0 s";
  if (!PositiveFinite(velocity_window_s)) return "velocity_window_s must be > 0 s";
  return {};
}

SyncEstimate EstimateSyncOffset(const camera::Camera& a, const std::vector<SyncSample>& samples_a,
                                const camera::Camera& b, std::vector<SyncSample> samples_b,
                                const SyncOptions& o) {
  if (const auto why = o.Validate(); !why.empty()) throw ConfigError("sync: " + why);
  std::sort(samples_b.begin(), samples_b.end(),
            [](const SyncSample& x, const SyncSample& y) { return x.t < y.t; });
  const Scan scan{a, samples_a, b, samples_b, FromSeconds(o.max_gap_s)};
  SyncEstimate r;
  // The same pairs at every offset scanned: the cost then changes with the
  // offset alone, not with which samples find a bracket.
  std::vector<std::size_t> use;
  for (std::size_t i = 0; i < samples_a.size(); ++i) {
    bool all = true;
    for (int k = -8; k <= 8 && all; ++k) all = scan.Usable(i, k * o.range_s / 8);
    if (all) use.push_back(i);
  }
  if (static_cast<int>(use.size()) < o.min_pairs) {
    r.why = fmt::format("{} pairs seen by both cameras over the offsets searched (at least {})",
                        use.size(), o.min_pairs);
    return r;
  }
  const double per_pair = 1.0 / static_cast<double>(use.size());
  // The cost (χ² over the pairs used, scaled to all of them) at offset d.
  const auto total = [&](double d) {
    const auto [c, n] = scan.Cost(use, d);
    return n > 0 ? c / n * static_cast<double>(use.size())
                 : std::numeric_limits<double>::infinity();
  };
  r.chi2_per_pair_at_zero = total(0.0) * per_pair;
  // Coarse over the range, then fine about the coarse minimum.
  const double coarse = std::min(o.range_s, 5 * o.step_s);
  const int coarse_steps = static_cast<int>(std::floor(o.range_s / coarse + 1e-9));
  double best_d = 0, best_c = std::numeric_limits<double>::infinity();
  for (int k = -coarse_steps; k <= coarse_steps; ++k) {
    const double c = total(k * coarse);
    if (c < best_c) {
      best_c = c;
      best_d = k * coarse;
    }
  }
  const bool at_edge = std::abs(best_d) >= coarse_steps * coarse - 1e-12;
  const int fine_steps = static_cast<int>(std::ceil(coarse / o.step_s)) + 1;
  std::vector<double> cost(static_cast<std::size_t>(2 * fine_steps + 1));
  int best = fine_steps;
  for (int k = -fine_steps; k <= fine_steps; ++k) {
    const std::size_t at = static_cast<std::size_t>(k + fine_steps);
    cost[at] = total(best_d + k * o.step_s);
    if (cost[at] < cost[static_cast<std::size_t>(best)]) best = k + fine_steps;
  }
  // A parabola fitted by least squares to the fine scan: its vertex is
  // the offset (over the whole fine window, not three steps about the
  // minimum, so that the noise's wander in the cost moves it less).
  double d = best_d + (best - fine_steps) * o.step_s;
  bool vertex_found = false;
  if (!at_edge) {
    Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
    Eigen::Vector3d atb = Eigen::Vector3d::Zero();
    for (int k = -fine_steps; k <= fine_steps; ++k) {
      const double c = cost[static_cast<std::size_t>(k + fine_steps)];
      if (!std::isfinite(c)) continue;
      const double x = k * o.step_s;
      const Eigen::Vector3d row(1.0, x, x * x);
      ata += row * row.transpose();
      atb += row * c;
    }
    const Eigen::Vector3d q = ata.ldlt().solve(atb);
    const double vertex = -q(1) / (2 * q(2));
    if (q(2) > 0 && std::abs(vertex) <= fine_steps * o.step_s) {
      d = best_d + vertex;
      vertex_found = true;
    }
  }
  // The σ from what the pairs' image motion says (a Gauss-Newton
  // curvature), not from the scanned cost, whose wander with the noise
  // would read information into a parked aircraft.
  const double curvature = vertex_found ? scan.Curvature(use, d, o.velocity_window_s) : 0.0;
  const auto [c, n] = scan.Cost(use, d);
  r.ok = true;
  r.offset_s = d;
  r.pairs = n;
  r.chi2_per_pair = n > 0 ? c / n : 0.0;
  if (curvature <= 0) {
    r.sigma_s = std::numeric_limits<double>::infinity();
    r.why = at_edge ? fmt::format("the best offset is at the end of the range searched (±{} s)",
                                  o.range_s)
                    : "the stereo residual does not change with the offset (no image motion across "
                      "the epipolar lines)";
    return r;
  }
  // Δχ² = 1, the pixels' σ scaled up by what the pairs disagree beyond them.
  const double reduced = n > 1 ? c / (n - 1) : 1.0;
  r.sigma_s = std::sqrt(2.0 / curvature) * std::sqrt(std::max(1.0, reduced));
  // Neighbouring pairs share camera b's samples (each is interpolated
  // between two), so their errors are not independent and the sum above
  // counts information twice. The sandwich estimate over blocks of
  // consecutive pairs (the scores' spread, block by block, over the
  // curvature squared) holds whatever the pairs share within a block, and
  // whatever the pixels' σ say of the noise: it is taken where there are
  // blocks enough for it.
  std::vector<std::size_t> order = use;
  std::sort(order.begin(), order.end(),
            [&](std::size_t x, std::size_t y) { return samples_a[x].t < samples_a[y].t; });
  constexpr std::size_t kBlock = 8;
  double spread = 0;
  std::size_t blocks = 0;
  for (std::size_t from = 0; from + kBlock <= order.size(); from += kBlock) {
    double sum = 0;
    for (std::size_t j = from; j < from + kBlock; ++j)
      if (const auto g = scan.Score(order[j], d)) sum += *g;
    spread += sum * sum;
    ++blocks;
  }
  // Var(Σψ) / (Σψ')², ψ' = the curvature (of χ², not of χ²/2: the 2s cancel).
  if (blocks >= 10) r.sigma_s = std::sqrt(spread) / curvature;
  r.trusted = r.sigma_s <= o.max_sigma_s;
  if (!r.trusted)
    r.why = fmt::format("σ {:.1f} ms is over the {:.1f} ms an applied offset may have",
                        r.sigma_s * 1e3, o.max_sigma_s * 1e3);
  return r;
}

}  // namespace deptrack::triangulate
