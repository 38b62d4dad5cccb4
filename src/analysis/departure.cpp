#include "deptrack/analysis/departure.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "deptrack/core/error.hpp"
#include "deptrack/site/site.hpp"

namespace deptrack::analysis {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
constexpr double kFt = 0.3048;
// A state is airborne when its height above the runway surface exceeds the
// ground-roll level by this much plus decision_sigma·σ.
constexpr double kAirborneAboveGroundM = 10 * kFt;
// The local gradient dh/dd is taken over this much track distance.
constexpr double kGradientBaseM = 150.0;
// The rate of heading change at the first turn is taken over this much.
constexpr double kTurnRateBaseM = 200.0;

double Wrap180(double deg) {
  deg = std::fmod(deg + 180.0, 360.0);
  if (deg < 0) deg += 360.0;
  return deg - 180.0;
}

double Quadratic(const Eigen::Vector3d& j, const Eigen::Matrix3d& cov) {
  return std::max(0.0, j.dot(cov * j));
}

// How figures are shown in a criteria set: TERPS in feet and ft/NM, PANS-OPS
// in metres and per cent.
struct Units {
  std::string length, gradient;
  double per_m = 1, gradient_per_unit = 1;  // value in display units = SI · factor
};
Units UnitsFor(CriteriaSet set) {
  if (set == CriteriaSet::kTerps) return {"ft", "ft/NM", kFtPerM, kFtPerM * kMPerNm};
  return {"m", "%", 1.0, 100.0};
}

// The profile's states as functions of track distance.
class Track {
 public:
  explicit Track(const Profile& p) : p_(p) {}
  double first_d() const { return p_.points.front().track_distance_m; }
  double last_d() const { return p_.points.back().track_distance_m; }

  struct At {
    double height_m, sigma_m, along_m, gradient;
    TimeNs t;
  };
  // Height at track distance d (linear between states), its σ including
  // the along-track error through the local gradient.
  At HeightAt(double d) const {
    const auto [a, b, w] = Between(d);
    At r;
    r.height_m = a.height_m + w * (b.height_m - a.height_m);
    const double sh = a.sigma_height_m + w * (b.sigma_height_m - a.sigma_height_m);
    const double sd = a.sigma_along_m + w * (b.sigma_along_m - a.sigma_along_m);
    r.along_m = a.along_m + w * (b.along_m - a.along_m);
    r.gradient = GradientAt(d);
    r.sigma_m = std::hypot(sh, r.gradient * sd);
    r.t = a.t + static_cast<TimeNs>(w * static_cast<double>(b.t - a.t));
    return r;
  }
  // dh/dd over kGradientBaseM around d (or what of it the track has).
  double GradientAt(double d) const {
    const double lo = std::max(first_d(), d - kGradientBaseM / 2);
    const double hi = std::min(last_d(), d + kGradientBaseM / 2);
    if (hi - lo < 1.0) return 0.0;
    const auto height = [&](double x) {
      const auto [a, b, w] = Between(x);
      return a.height_m + w * (b.height_m - a.height_m);
    };
    return (height(hi) - height(lo)) / (hi - lo);
  }

 private:
  struct Span {
    const ProfilePoint& a;
    const ProfilePoint& b;
    double w;  // d = a + w (b − a), clamped to [0, 1]
  };
  Span Between(double d) const {
    // Track distance never decreases: the first state at or beyond d, by
    // bisection (the surface check asks at every state).
    const auto& pts = p_.points;
    const auto it =
        std::partition_point(pts.begin() + 1, pts.end() - 1,
                             [d](const ProfilePoint& q) { return q.track_distance_m < d; });
    const ProfilePoint& b = *it;
    const ProfilePoint& a = *(it - 1);
    const double span = b.track_distance_m - a.track_distance_m;
    return {a, b, span > 0 ? std::clamp((d - a.track_distance_m) / span, 0.0, 1.0) : 0.0};
  }
  const Profile& p_;
};

class Builder {
 public:
  Builder(const Profile& p, const RunwayGeometry& g, const AnalysisOptions& o)
      : p_(p), g_(g), o_(o), c_(CriteriaFor(o.criteria)), u_(UnitsFor(o.criteria)), track_(p) {}

  DepartureAnalysis Run() {
    Airborne();
    Liftoff();
    DerCrossing();
    for (const auto& [from, to] : o_.segments_nm) Gradient(from, to);
    Surface();
    Turn();
    Lateral();
    Containment();
    for (const Obstacle& ob : g_.obstacles) ObstacleFigures(ob);
    DepartureAnalysis a;
    a.criteria = c_;
    a.options = o_;
    a.profile = p_;
    a.figures = std::move(figures_);
    for (const Figure& f : a.figures) {
      if (f.verdict == Verdict::kFail) a.failed.push_back(f.key);
      if (f.verdict == Verdict::kUndecided) a.undecided.push_back(f.key);
      if (f.verdict == Verdict::kNotDecidable) a.not_decidable.push_back(f.key);
    }
    return a;
  }

 private:
  // Height of the runway surface above E under a point (linear between the
  // ends over the runway; the DER's level beyond it, where the terrain is
  // not known).
  double SurfaceM(double along) const {
    const double length = g_.runway.length_m();
    const double over = along < 0 ? std::min(1.0, -along / length) : 0.0;
    return g_.runway.start_height_m() * over - g_.elevation_offset_m;
  }
  double AboveSurface(const ProfilePoint& q) const { return q.height_m - SurfaceM(q.along_m); }

  void Airborne() {
    const auto& pts = p_.points;
    // Ground roll: the leading states within 10 m of the surface that are not
    // climbing; their median is the height of the reference point on wheels.
    std::vector<double> ground;
    for (const ProfilePoint& q : pts) {
      const double h = AboveSurface(q);
      if (h > 10.0 || std::abs(q.climb_rate_mps) > 1.0) break;
      ground.push_back(h);
    }
    if (ground.size() >= 5) {
      std::nth_element(ground.begin(), ground.begin() + ground.size() / 2, ground.end());
      ground_level_m_ = ground[ground.size() / 2];
      has_ground_roll_ = true;
    }
    first_airborne_ = pts.size();
    for (size_t i = 0; i < pts.size(); ++i) {
      if (AboveSurface(pts[i]) - o_.decision_sigma * pts[i].sigma_height_m >
          ground_level_m_ + kAirborneAboveGroundM) {
        first_airborne_ = i;
        break;
      }
    }
    if (first_airborne_ == pts.size()) {
      double highest = -1e300;
      for (const ProfilePoint& q : pts) highest = std::max(highest, AboveSurface(q));
      throw InputError(fmt::format(
          "the track never leaves the runway: its highest state is {:.1f} m ({:.0f} ft) above "
          "the runway surface, not clearly ({} σ) above the ground roll",
          highest, highest * kFtPerM, o_.decision_sigma));
    }
  }

  Figure Make(std::string key, std::string label, std::string unit) const {
    Figure f;
    f.key = std::move(key);
    f.label = std::move(label);
    f.unit = std::move(unit);
    return f;
  }
  void Decide(Figure& f) const {
    if (!std::isfinite(f.margin) || !std::isfinite(f.margin_sigma)) {
      f.verdict = Verdict::kNotDecidable;
      return;
    }
    const double k = o_.decision_sigma * f.margin_sigma;
    f.verdict = f.margin >= k    ? Verdict::kPass
                : f.margin <= -k ? Verdict::kFail
                                 : Verdict::kUndecided;
  }
  // A figure measured at a point of the track and its margin over the limit
  // (σ: the figure's and the limit's own), decided.
  void SetAt(Figure& f, const Track::At& at, double value, double sigma,
             double limit_sigma = 0.0) const {
    f.value = value;
    f.sigma = sigma;
    f.margin = f.value - f.limit;
    f.margin_sigma = std::hypot(f.sigma, limit_sigma);
    f.at_along_m = at.along_m;
    f.at_height_m = at.height_m;
    f.at_t = at.t;
    f.has_time = true;
    Decide(f);
  }
  void SetPoint(Figure& f, const ProfilePoint& q) const {
    f.at_along_m = q.along_m;
    f.at_height_m = q.height_m;
    f.at_t = q.t;
    f.has_time = true;
  }
  std::string Ft(double m) const { return fmt::format("{:.0f} {}", m * u_.per_m, u_.length); }
  std::string Nm(double m) const { return fmt::format("{:.2f} NM", m / kMPerNm); }

  void Liftoff() {
    Figure f =
        Make("liftoff_along", "Liftoff point (from the DER, negative on the runway)", u_.length);
    const auto& pts = p_.points;
    if (!has_ground_roll_) {
      f.verdict = Verdict::kInfo;
      f.note =
          fmt::format("the track starts airborne, {} above the runway", Ft(AboveSurface(pts[0])));
      figures_.push_back(f);
      return;
    }
    // Where the height above the surface first rises kAirborneAboveGroundM
    // above the ground-roll level (interpolated between states).
    const double level = ground_level_m_ + kAirborneAboveGroundM;
    for (size_t i = 1; i < pts.size(); ++i) {
      const double h0 = AboveSurface(pts[i - 1]), h1 = AboveSurface(pts[i]);
      if (h1 < level || h0 >= level) continue;
      const double w = (level - h0) / (h1 - h0);
      const double along = pts[i - 1].along_m + w * (pts[i].along_m - pts[i - 1].along_m);
      const double slope = (h1 - h0) / std::max(1e-3, pts[i].along_m - pts[i - 1].along_m);
      const double gradient = std::max(0.02, std::abs(slope));
      const double sigma = std::hypot(pts[i].sigma_along_m, pts[i].sigma_height_m / gradient);
      f.value = along * u_.per_m;
      f.sigma = sigma * u_.per_m;
      SetPoint(f, pts[i]);
      f.note = fmt::format("{} above the ground-roll height", Ft(kAirborneAboveGroundM));
      figures_.push_back(f);
      return;
    }
    f.verdict = Verdict::kInfo;
    f.note = "no rise above the ground roll found";
    figures_.push_back(f);
  }

  void DerCrossing() {
    Figure f = Make("der_crossing_height", "Height over the DER", u_.length);
    f.limit = c_.der_crossing_height_m * u_.per_m;
    if (p_.starts_after_der) {
      f.verdict = Verdict::kNotDecidable;
      f.note = fmt::format("the track starts {} beyond the DER", Ft(p_.points[0].along_m));
    } else if (track_.last_d() < 0) {
      f.verdict = Verdict::kNotDecidable;
      f.note = "the track ends before the DER";
    } else {
      const Track::At at = track_.HeightAt(0.0);
      SetAt(f, at, at.height_m * u_.per_m, at.sigma_m * u_.per_m);
    }
    figures_.push_back(f);
  }

  void Gradient(double from_nm, double to_nm) {
    const std::string key = fmt::format("gradient_{}_{}nm", from_nm, to_nm);
    Figure f =
        Make(key, fmt::format("Climb gradient {}–{} NM from the DER", from_nm, to_nm), u_.gradient);
    f.limit = c_.min_gradient * u_.gradient_per_unit;
    const double d1 = from_nm * kMPerNm, d2 = to_nm * kMPerNm;
    if (track_.last_d() < d2) {
      f.verdict = Verdict::kNotDecidable;
      f.note = track_.last_d() < 0
                   ? std::string("the track ends before the DER")
                   : fmt::format("the track ends at {} from the DER", Nm(track_.last_d()));
    } else if (d1 > 0 && track_.first_d() > d1) {
      f.verdict = Verdict::kNotDecidable;
      f.note = fmt::format("the track starts at {} from the DER", Nm(track_.first_d()));
    } else {
      const Track::At end = track_.HeightAt(d2);
      double h1 = c_.gradient_origin_m, s1 = 0.0;
      if (d1 > 0) {
        const Track::At start = track_.HeightAt(d1);
        h1 = start.height_m;
        s1 = start.sigma_m;
      } else {
        f.note = fmt::format("from {} above the DER elevation", Ft(c_.gradient_origin_m));
      }
      // The two ends' errors are taken as independent: the shared
      // (systematic) part of them cancels in a difference, so this bounds it.
      const double g = (end.height_m - h1) / (d2 - d1);
      const double sg = std::hypot(end.sigma_m, s1) / (d2 - d1);
      SetAt(f, end, g * u_.gradient_per_unit, sg * u_.gradient_per_unit);
    }
    figures_.push_back(f);
  }

  // The per-state rule of a surface or an area: the figure is the smallest
  // margin (with its σ); it fails if any state is clearly on the wrong side,
  // passes if every one is clearly on the right side.
  struct Worst {
    bool any = false, any_fail = false, all_pass = true;
    double margin = 0, sigma = 0;
    size_t index = 0;
    void Add(double m, double s, size_t i, double k) {
      if (!any || m < margin) {
        margin = m;
        sigma = s;
        index = i;
      }
      any = true;
      any_fail |= m <= -k * s;
      all_pass &= m >= k * s;
    }
  };
  void FromWorst(Figure& f, const Worst& w) {
    f.value = w.margin * u_.per_m;
    f.sigma = w.sigma * u_.per_m;
    f.margin = f.value;
    f.margin_sigma = f.sigma;
    f.limit = 0;
    SetPoint(f, p_.points[w.index]);
    f.verdict = w.any_fail ? Verdict::kFail : w.all_pass ? Verdict::kPass : Verdict::kUndecided;
  }

  void Surface() {
    Figure f = Make("surface_clearance", "Closest approach to the " + c_.surface_name, u_.length);
    Worst w;
    const auto& pts = p_.points;
    for (size_t i = 0; i < pts.size(); ++i) {
      const ProfilePoint& q = pts[i];
      if (q.track_distance_m < 0) continue;
      const double d = q.track_distance_m;
      const double m = q.height_m - (c_.surface_origin_m + c_.surface_gradient * d);
      const double slope = track_.GradientAt(d) - c_.surface_gradient;
      w.Add(m, std::hypot(q.sigma_height_m, slope * q.sigma_along_m), i, o_.decision_sigma);
    }
    if (!w.any) {
      f.verdict = Verdict::kNotDecidable;
      f.note = "the track ends before the DER";
    } else {
      FromWorst(f, w);
      f.note = fmt::format("over {} to {} of track", Nm(std::max(0.0, track_.first_d())),
                           Nm(track_.last_d()));
    }
    figures_.push_back(f);
  }

  void Turn() {
    Figure f = Make("turn_height", "Height at the first turn", u_.length);
    f.limit = c_.min_turn_height_m * u_.per_m;
    const auto& pts = p_.points;
    const double bearing = g_.runway.departure_bearing_deg();
    double highest = 0;
    for (size_t i = first_airborne_; i < pts.size(); ++i) {
      const ProfilePoint& q = pts[i];
      highest = std::max(highest, q.height_m);
      const double off = std::abs(Wrap180(q.track_deg - bearing));
      if (off <= o_.turn_heading_change_deg) continue;
      turn_index_ = i;
      // Where the heading change crossed the threshold, between i-1 and i.
      const ProfilePoint& a = pts[i > first_airborne_ ? i - 1 : i];
      const double off_a = std::abs(Wrap180(a.track_deg - bearing));
      const double w =
          off > off_a ? std::clamp((o_.turn_heading_change_deg - off_a) / (off - off_a), 0.0, 1.0)
                      : 1.0;
      const double d = a.track_distance_m + w * (q.track_distance_m - a.track_distance_m);
      const Track::At at = track_.HeightAt(d);
      // The heading's σ moves the crossing along the track by σψ / (dψ/ds),
      // and the height by the gradient times that.
      // The rate of heading change over kTurnRateBaseM about the crossing
      // (one state's step is mostly noise).
      size_t j0 = first_airborne_, j1 = i;
      while (j0 + 1 < i && pts[j0].track_distance_m < d - kTurnRateBaseM / 2) ++j0;
      while (j1 + 1 < pts.size() && pts[j1 + 1].track_distance_m <= d + kTurnRateBaseM / 2) ++j1;
      const double ds = std::max(1.0, pts[j1].track_distance_m - pts[j0].track_distance_m);
      const double turned = std::abs(Wrap180(pts[j1].track_deg - pts[j0].track_deg));
      const double rate = std::max(1e-4, turned / ds);  // deg per m
      const double shift_m = std::min(1000.0, q.sigma_track_deg / rate);
      const double sigma = std::hypot(at.sigma_m, at.gradient * shift_m);
      f.note = fmt::format("ground track {:.0f}° off the runway's at {} from the DER",
                           o_.turn_heading_change_deg, Nm(d));
      SetAt(f, at, at.height_m * u_.per_m, sigma * u_.per_m);
      figures_.push_back(f);
      return;
    }
    const ProfilePoint& last = pts.back();
    if (last.height_m - o_.decision_sigma * last.sigma_height_m >= c_.min_turn_height_m) {
      f.verdict = Verdict::kPass;
      f.note = fmt::format("no turn below {}: tracked straight to {}", Ft(c_.min_turn_height_m),
                           Ft(highest));
    } else {
      f.verdict = Verdict::kNotDecidable;
      f.note = fmt::format("no turn seen, but the track ends at {}, below the {} turn height",
                           Ft(last.height_m), Ft(c_.min_turn_height_m));
    }
    figures_.push_back(f);
  }

  // States beyond the DER and before the first turn.
  size_t StraightEnd() const { return turn_index_ ? *turn_index_ : p_.points.size(); }

  void Lateral() {
    Figure f =
        Make("max_lateral_deviation", "Largest offset from the extended centreline", u_.length);
    const auto& pts = p_.points;
    bool any = false;
    for (size_t i = 0; i < StraightEnd(); ++i) {
      const ProfilePoint& q = pts[i];
      if (q.track_distance_m < 0) continue;
      if (!any || std::abs(q.cross_m) > std::abs(f.value / u_.per_m)) {
        f.value = q.cross_m * u_.per_m;
        f.sigma = q.sigma_cross_m * u_.per_m;
        SetPoint(f, q);
      }
      any = true;
    }
    f.verdict = Verdict::kInfo;
    f.note =
        any ? "beyond the DER, before the first turn; positive right" : "no state beyond the DER";
    figures_.push_back(f);
  }

  void Containment() {
    Figure f =
        Make("climb_area_containment", "Smallest margin inside the initial climb area", u_.length);
    const auto& pts = p_.points;
    const double splay = std::tan(c_.area_splay_deg * kDeg);
    Worst w;
    bool reached = false;
    for (size_t i = 0; i < StraightEnd(); ++i) {
      const ProfilePoint& q = pts[i];
      if (q.track_distance_m < 0) continue;
      if (q.height_m >= c_.min_turn_height_m) {
        reached = true;
        break;
      }
      const double half = c_.area_half_width_m + std::max(0.0, q.along_m) * splay;
      w.Add(half - std::abs(q.cross_m), std::hypot(q.sigma_cross_m, splay * q.sigma_along_m), i,
            o_.decision_sigma);
    }
    reached |= turn_index_.has_value();
    if (!w.any) {
      f.verdict = Verdict::kNotDecidable;
      f.note = "no state beyond the DER below the turn height";
    } else {
      FromWorst(f, w);
      if (!reached && f.verdict != Verdict::kFail) {
        f.verdict = Verdict::kNotDecidable;
        f.note = fmt::format("inside up to where the track ends, {}; the area extends to {}",
                             Ft(pts.back().height_m), Ft(c_.min_turn_height_m));
      } else {
        f.note = fmt::format("±{} at the DER, splaying {}° each side, up to {}",
                             Ft(c_.area_half_width_m), c_.area_splay_deg, Ft(c_.min_turn_height_m));
      }
    }
    figures_.push_back(f);
  }

  void ObstacleFigures(const Obstacle& ob) {
    const Eigen::Vector3d top = g_.frame.EnuFromLla(ob.top);
    const geo::RunwayCoords rc = g_.runway.FromEnu(top);
    const double oh = rc.height_m - g_.elevation_offset_m;  // O − E
    const std::string base = "obstacle_" + ob.name;
    Figure v = Make(base + "_vertical", "Vertical clearance over " + ob.name, u_.length);
    Figure s = Make(base + "_slant", "Slant clearance to " + ob.name, u_.length);
    Figure gr = Make(base + "_gradient", "Climb gradient against the one " + ob.name + " needs",
                     u_.gradient);
    if (rc.along_m <= 0) {
      const std::string note = fmt::format(
          "lies behind the DER ({} along the runway): departure criteria assess obstacles "
          "beyond it",
          Ft(rc.along_m));
      for (Figure* f : {&v, &s, &gr}) {
        f->verdict = Verdict::kInfo;
        f->note = note;
        figures_.push_back(*f);
      }
      return;
    }
    const auto& pts = p_.points;
    // Nearest in plan, and nearest in 3-D.
    size_t plan = 0, slant = 0;
    double best_plan = 1e300, best_slant = 1e300;
    for (size_t i = 0; i < pts.size(); ++i) {
      const double dx = pts[i].along_m - rc.along_m, dy = pts[i].cross_m - rc.cross_m;
      const double dz = pts[i].height_m - oh;
      const double p2 = dx * dx + dy * dy, s2 = p2 + dz * dz;
      if (p2 < best_plan) best_plan = p2, plan = i;
      if (s2 < best_slant) best_slant = s2, slant = i;
    }
    const double acc = ob.sigma_m;
    {
      const ProfilePoint& q = pts[plan];
      v.value = (q.height_m - oh) * u_.per_m;
      v.sigma = std::hypot(q.sigma_height_m, acc) * u_.per_m;
      SetPoint(v, q);
      v.verdict = Verdict::kInfo;
      v.note = fmt::format("at the state nearest in plan, {} from it", Ft(std::sqrt(best_plan)));
    }
    {
      const ProfilePoint& q = pts[slant];
      const Eigen::Vector3d d(q.along_m - rc.along_m, q.cross_m - rc.cross_m, q.height_m - oh);
      const double r = d.norm();
      const Eigen::Vector3d u = r > 0 ? Eigen::Vector3d(d / r) : Eigen::Vector3d::UnitZ();
      const double var = u.x() * u.x() * q.sigma_along_m * q.sigma_along_m +
                         u.y() * u.y() * q.sigma_cross_m * q.sigma_cross_m +
                         u.z() * u.z() * q.sigma_height_m * q.sigma_height_m + acc * acc;
      s.value = r * u_.per_m;
      s.sigma = std::sqrt(var) * u_.per_m;
      SetPoint(s, q);
      s.verdict = Verdict::kInfo;
    }
    // The gradient the obstacle needs, from the DER to it, against the
    // aircraft's own over the same distance.
    const double dist = rc.along_m;
    double need = 0, need_sigma = 0;
    if (c_.set == CriteriaSet::kTerps) {
      need = oh / ((1.0 - c_.obstacle_roc_fraction) * dist);
      need_sigma = acc / ((1.0 - c_.obstacle_roc_fraction) * dist);
    } else {
      need = (oh - c_.surface_origin_m) / dist + c_.obstacle_moc_gradient;
      need_sigma = acc / dist;
    }
    const bool binding = need > c_.min_gradient;
    need = std::max(need, c_.min_gradient);
    gr.limit = need * u_.gradient_per_unit;
    if (track_.last_d() < dist || track_.first_d() > dist) {
      gr.verdict = Verdict::kNotDecidable;
      gr.note = fmt::format("the obstacle is {} from the DER, the track covers {} to {}", Nm(dist),
                            Nm(std::max(0.0, track_.first_d())), Nm(track_.last_d()));
    } else {
      const Track::At at = track_.HeightAt(dist);
      const double g = (at.height_m - c_.gradient_origin_m) / dist;
      gr.note = binding ? fmt::format("the obstacle, {} from the DER, needs more than the minimum",
                                      Nm(dist))
                        : "the minimum gradient covers the obstacle";
      SetAt(gr, at, g * u_.gradient_per_unit, at.sigma_m / dist * u_.gradient_per_unit,
            binding ? need_sigma * u_.gradient_per_unit : 0.0);
    }
    figures_.push_back(v);
    figures_.push_back(s);
    figures_.push_back(gr);
  }

  const Profile& p_;
  const RunwayGeometry& g_;
  const AnalysisOptions& o_;
  Criteria c_;
  Units u_;
  Track track_;
  std::vector<Figure> figures_;
  double ground_level_m_ = 0;
  bool has_ground_roll_ = false;
  size_t first_airborne_ = 0;
  std::optional<size_t> turn_index_;
};

}  // namespace

std::string_view ToString(CriteriaSet c) { return c == CriteriaSet::kTerps ? "terps" : "pans-ops"; }

std::optional<CriteriaSet> ParseCriteriaSet(std::string_view s) {
  if (s == "terps") return CriteriaSet::kTerps;
  if (s == "pans-ops") return CriteriaSet::kPansOps;
  return std::nullopt;
}

std::string_view ToString(Verdict v) {
  switch (v) {
    case Verdict::kPass:
      return "pass";
    case Verdict::kFail:
      return "fail";
    case Verdict::kUndecided:
      return "undecided";
    case Verdict::kNotDecidable:
      return "not-decidable";
    case Verdict::kInfo:
      break;
  }
  return "info";
}

Criteria CriteriaFor(CriteriaSet set) {
  Criteria c;
  c.set = set;
  if (set == CriteriaSet::kTerps) {
    c.name = "FAA TERPS";
    c.der_crossing_height_m = 35 * kFt;
    c.min_gradient = 200 * kFt / kMPerNm;
    c.gradient_origin_m = 0;
    c.surface_origin_m = 0;
    c.surface_gradient = 152 * kFt / kMPerNm;
    c.surface_name = "40:1 obstacle clearance surface";
    c.min_turn_height_m = 400 * kFt;
    c.area_half_width_m = 500 * kFt;
    c.obstacle_roc_fraction = 0.24;
  } else {
    c.name = "ICAO PANS-OPS";
    c.der_crossing_height_m = 5.0;
    c.min_gradient = 0.033;
    c.gradient_origin_m = 5.0;
    c.surface_origin_m = 5.0;
    c.surface_gradient = 0.025;
    c.surface_name = "2.5 % obstacle identification surface";
    c.min_turn_height_m = 120.0;
    c.area_half_width_m = 150.0;
    c.obstacle_moc_gradient = 0.008;
  }
  c.area_splay_deg = 15.0;
  return c;
}

std::string AnalysisOptions::Validate() const {
  if (!(decision_sigma >= 1 && decision_sigma <= 10))
    return fmt::format("decision_sigma = {} must be in [1, 10]", decision_sigma);
  if (!(turn_heading_change_deg >= 1 && turn_heading_change_deg <= 90))
    return fmt::format("turn_heading_change_deg = {} must be in [1, 90] degrees",
                       turn_heading_change_deg);
  for (const auto& [from, to] : segments_nm) {
    if (!(from >= 0 && to > from && to <= 50))
      return fmt::format("segments_nm: [{}, {}] must satisfy 0 <= from < to <= 50 NM", from, to);
  }
  return "";
}

RunwayGeometry RunwayGeometryFromSite(const site::Site& site) {
  if (const std::string problem = site.Validate(); !problem.empty()) throw ConfigError(problem);
  RunwayGeometry g{site.Frame(), site.Runway(), 0.0, site.geoid_separation_m, {}};
  if (!site.runway_clearway_end.empty()) {
    const double der = site.Point(site.runway_departure_end).lla.h_ellipsoid_m;
    const double clearway = site.Point(site.runway_clearway_end).lla.h_ellipsoid_m;
    g.elevation_offset_m = std::max(0.0, clearway - der);
  }
  for (const site::SiteObstacle& o : site.obstacles)
    g.obstacles.push_back({o.name, site.Point(o.point).lla, o.accuracy_m});
  return g;
}

Profile MakeProfile(const std::vector<TrackState>& track, TimeBase base, const RunwayGeometry& g) {
  if (track.size() < 2)
    throw InputError(
        fmt::format("a departure needs at least two track states, the track has {}", track.size()));
  Profile p;
  p.base = base;
  const Eigen::Vector3d a = g.runway.along_unit_enu(), r = g.runway.right_unit_enu();
  double path = 0;
  for (size_t i = 0; i < track.size(); ++i) {
    const TrackState& s = track[i];
    if (!s.p_enu_m.allFinite() || !s.v_enu_mps.allFinite() || !s.p_cov_m2.allFinite() ||
        !s.v_cov.allFinite())
      throw InputError(fmt::format("track state {} has a value that is not finite", i + 1));
    if (i > 0 && s.t <= track[i - 1].t)
      throw InputError(fmt::format("track state {}: its time is not after the one before", i + 1));
    ProfilePoint q;
    q.t = s.t;
    const geo::RunwayCoords rc = g.runway.FromEnu(s.p_enu_m);
    q.along_m = rc.along_m;
    q.cross_m = rc.cross_m;
    q.height_m = rc.height_m - g.elevation_offset_m;
    q.sigma_along_m = std::sqrt(Quadratic(a, s.p_cov_m2));
    q.sigma_cross_m = std::sqrt(Quadratic(r, s.p_cov_m2));
    q.sigma_height_m = std::sqrt(Quadratic(Eigen::Vector3d::UnitZ(), s.p_cov_m2));
    const Eigen::Vector3d v = s.v_enu_mps;
    const double gs = std::hypot(v.x(), v.y());
    q.ground_speed_mps = gs;
    q.climb_rate_mps = v.z();
    q.sigma_climb_rate_mps = std::sqrt(std::max(0.0, s.v_cov(2, 2)));
    if (gs > 0.5) {
      const Eigen::Vector3d along_v(v.x() / gs, v.y() / gs, 0),
          across_v(v.y() / gs, -v.x() / gs, 0);
      q.sigma_ground_speed_mps = std::sqrt(Quadratic(along_v, s.v_cov));
      q.sigma_track_deg = std::min(180.0, std::sqrt(Quadratic(across_v, s.v_cov)) / gs / kDeg);
      q.track_deg = std::fmod(std::atan2(v.x(), v.y()) / kDeg + 360.0, 360.0);
    } else {
      q.sigma_ground_speed_mps = std::sqrt(std::max(0.0, s.v_cov(0, 0) + s.v_cov(1, 1)));
      q.track_deg = g.runway.departure_bearing_deg();
      q.sigma_track_deg = 180.0;
    }
    const geo::Lla lla = g.frame.LlaFromEnu(s.p_enu_m);
    q.lat_deg = lla.lat_deg;
    q.lon_deg = lla.lon_deg;
    q.h_ellipsoid_m = lla.h_ellipsoid_m;
    q.segment = s.segment;
    if (i > 0) {
      const ProfilePoint& prev = p.points.back();
      path += std::hypot(q.along_m - prev.along_m, q.cross_m - prev.cross_m);
    }
    q.track_distance_m = path;  // path length so far; shifted below
    p.points.push_back(q);
  }
  // Zero track distance where the track crosses the DER (along = 0); a
  // track that starts beyond it is taken to have come straight from it.
  auto& pts = p.points;
  double zero = 0;
  if (pts.front().along_m >= 0) {
    p.starts_after_der = pts.front().along_m > 0;
    zero = -pts.front().along_m;
  } else if (pts.back().along_m < 0) {
    zero = pts.back().track_distance_m - pts.back().along_m;
  } else {
    size_t i = 1;
    while (pts[i].along_m < 0) ++i;
    const double a0 = pts[i - 1].along_m, a1 = pts[i].along_m;
    const double w = a1 > a0 ? -a0 / (a1 - a0) : 0.0;
    zero =
        pts[i - 1].track_distance_m + w * (pts[i].track_distance_m - pts[i - 1].track_distance_m);
  }
  for (ProfilePoint& q : pts) q.track_distance_m -= zero;
  return p;
}

const Figure* DepartureAnalysis::Find(std::string_view key) const {
  for (const Figure& f : figures)
    if (f.key == key) return &f;
  return nullptr;
}

DepartureAnalysis Analyze(const Profile& profile, const RunwayGeometry& geometry,
                          const AnalysisOptions& options) {
  if (const std::string problem = options.Validate(); !problem.empty())
    throw ConfigError("analysis options: " + problem);
  if (profile.points.size() < 2)
    throw InputError(fmt::format("a departure needs at least two track states, the track has {}",
                                 profile.points.size()));
  return Builder(profile, geometry, options).Run();
}

}  // namespace deptrack::analysis
