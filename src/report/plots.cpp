// The report's plots: plan view, vertical profile, a day's profiles, and
// the distribution of a margin. Units on the page: metres in plan, NM and
// ft in profile (1 NM = 1852 m, 1 ft = 0.3048 m).
#include <fmt/core.h>
#include <plplot.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include "deptrack/report/report.hpp"
#include "report/plplot_session.hpp"

namespace deptrack::report {
namespace {

using plot::LegendEntry;
constexpr double kMetresPerNm = 1852.0;
constexpr double kMetresPerFt = 0.3048;
constexpr double kInf = std::numeric_limits<double>::infinity();

double Nm(double m) { return m / kMetresPerNm; }
double Ft(double m) { return m / kMetresPerFt; }

struct Range {
  double lo = kInf, hi = -kInf;
  void Add(double v) {
    if (!std::isfinite(v)) return;
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  bool Empty() const { return !(lo <= hi); }
  // Widened by `fraction` of the span on both sides (at least `min_pad`).
  Range Padded(double fraction, double min_pad) const {
    Range r = *this;
    if (r.Empty()) r = {0, 1};
    const double pad = std::max((r.hi - r.lo) * fraction, min_pad);
    return {r.lo - pad, r.hi + pad};
  }
};

// A polyline, broken where a coordinate is not finite.
void Polyline(const std::vector<double>& x, const std::vector<double>& y) {
  std::vector<PLFLT> px, py;
  const auto flush = [&] {
    if (px.size() >= 2) plline(static_cast<PLINT>(px.size()), px.data(), py.data());
    px.clear();
    py.clear();
  };
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (std::isfinite(x[i]) && std::isfinite(y[i])) {
      px.push_back(x[i]);
      py.push_back(y[i]);
    } else {
      flush();
    }
  }
  flush();
}

void Line(int color, int style, double width) {
  plcol0(color);
  pllsty(style);
  plwidth(width);
}

// Viewport with room for labels and the title; grid then box with ticks.
void Axes(double x0, double x1, double y0, double y1, const std::string& xlabel,
          const std::string& ylabel, const std::string& title) {
  plwind(x0, x1, y0, y1);
  Line(plot::kGrid, 1, 0.8);
  plbox("g", 0, 0, "g", 0, 0);
  Line(plot::kInk, 1, 1.2);
  plbox("bcnst", 0, 0, "bcnstv", 0, 0);
  pllab(plot::Text(xlabel).c_str(), plot::Text(ylabel).c_str(), plot::Text(title).c_str());
}

void StandardViewport() { plvpor(0.105, 0.97, 0.10, 0.91); }

std::string VerdictText(const std::string& v) {
  if (v == "pass") return "PASS";
  if (v == "fail") return "FAIL";
  if (v == "incomplete") return "INCOMPLETE";
  return "UNDECIDED";
}

// Height of the 3σ band's edges, ft.
struct Profile {
  std::vector<double> x_nm, h_ft, lo_ft, hi_ft;
};
Profile ProfileFt(const std::vector<ProfileSample>& samples) {
  Profile p;
  for (const auto& s : samples) {
    p.x_nm.push_back(Nm(s.track_distance_m));
    p.h_ft.push_back(Ft(s.height_m));
    const double sig = std::isfinite(s.sigma_height_m) ? s.sigma_height_m : 0.0;
    p.lo_ft.push_back(Ft(s.height_m - 3 * sig));
    p.hi_ft.push_back(Ft(s.height_m + 3 * sig));
  }
  return p;
}

// The band as one filled polygon per run of finite samples.
void Band(const Profile& p) {
  std::vector<PLFLT> x, y;
  const auto flush = [&](std::size_t from, std::size_t to) {  // [from, to)
    if (to - from < 2) return;
    x.clear();
    y.clear();
    for (std::size_t i = from; i < to; ++i) {
      x.push_back(p.x_nm[i]);
      y.push_back(p.hi_ft[i]);
    }
    for (std::size_t i = to; i-- > from;) {
      x.push_back(p.x_nm[i]);
      y.push_back(p.lo_ft[i]);
    }
    plfill(static_cast<PLINT>(x.size()), x.data(), y.data());
  };
  std::size_t start = 0;
  for (std::size_t i = 0; i <= p.x_nm.size(); ++i) {
    const bool ok = i < p.x_nm.size() && std::isfinite(p.x_nm[i]) && std::isfinite(p.lo_ft[i]) &&
                    std::isfinite(p.hi_ft[i]);
    if (!ok) {
      flush(start, i);
      start = i + 1;
    }
  }
}

// The criteria lines from the DER to x1_nm (ft against NM). Adds legend
// entries.
void CriteriaLines(const Criteria& c, double x0_nm, double x1_nm,
                   std::vector<LegendEntry>& legend) {
  const double x0 = std::max(0.0, x0_nm);
  if (std::isfinite(c.surface_origin_m) && std::isfinite(c.surface_gradient)) {
    Line(plot::kSurface, 1, 2.0);
    pljoin(x0, Ft(c.surface_origin_m + c.surface_gradient * x0 * kMetresPerNm), x1_nm,
           Ft(c.surface_origin_m + c.surface_gradient * x1_nm * kMetresPerNm));
    const std::string name = c.surface_name.empty() ? "obstacle surface" : c.surface_name;
    legend.push_back({fmt::format("{} ({:.0f} ft/NM)", name, Ft(c.surface_gradient * kMetresPerNm)),
                      LegendEntry::kLine, plot::kSurface, 1, 2.0, ""});
  }
  if (std::isfinite(c.gradient_origin_m) && std::isfinite(c.min_gradient)) {
    Line(plot::kGradient, 2, 2.0);
    pljoin(x0, Ft(c.gradient_origin_m + c.min_gradient * x0 * kMetresPerNm), x1_nm,
           Ft(c.gradient_origin_m + c.min_gradient * x1_nm * kMetresPerNm));
    legend.push_back({fmt::format("min climb gradient ({:.0f} ft/NM, {:.1f} %)",
                                  Ft(c.min_gradient * kMetresPerNm), 100 * c.min_gradient),
                      LegendEntry::kLine, plot::kGradient, 2, 2.0, ""});
  }
  if (std::isfinite(c.min_turn_height_m)) {
    Line(plot::kTurn, 3, 1.6);
    pljoin(x0, Ft(c.min_turn_height_m), x1_nm, Ft(c.min_turn_height_m));
    legend.push_back({fmt::format("min turn height ({:.0f} ft)", Ft(c.min_turn_height_m)),
                      LegendEntry::kLine, plot::kTurn, 3, 1.6, ""});
  }
}

// The DER: a vertical line at 0 NM, labelled at its foot.
void DerLine(double x0, double x1, double y0, double y1) {
  Line(plot::kInk, 1, 1.4);
  pljoin(0, y0, 0, y1);
  plcol0(plot::kInk);
  plptex(0.008 * (x1 - x0), y0 + 0.025 * (y1 - y0), 1, 0, 0, "DER");
}

// "2013-07-26 11:29:13Z" of an ISO 8601 stamp (the title has no room for
// nanoseconds); anything else as it is.
std::string ShortUtc(const std::string& utc) {
  if (utc.size() < 19 || utc[10] != 'T') return utc;
  return utc.substr(0, 10) + " " + utc.substr(11, 8) + "Z";
}

std::string Title(const Departure& d) {
  std::string t = d.id + " · " + d.runway;
  if (!d.aircraft_type.empty()) t += " · " + d.aircraft_type;
  t += " · " + ShortUtc(d.first_utc) + " · " + VerdictText(d.verdict);
  return t;
}

// The corner of the window (PL_POSITION_* bits) whose quarter-sized box
// holds the fewest of the points, for the legend.
int EmptiestCorner(const std::vector<PointEn>& points, double x0, double x1, double y0, double y1) {
  const int corners[4] = {PL_POSITION_TOP | PL_POSITION_RIGHT, PL_POSITION_TOP | PL_POSITION_LEFT,
                          PL_POSITION_BOTTOM | PL_POSITION_RIGHT,
                          PL_POSITION_BOTTOM | PL_POSITION_LEFT};
  int best = corners[0];
  std::size_t fewest = std::numeric_limits<std::size_t>::max();
  for (const int c : corners) {
    const bool right = (c & PL_POSITION_RIGHT) != 0, top = (c & PL_POSITION_TOP) != 0;
    const double bx0 = right ? x1 - 0.45 * (x1 - x0) : x0, bx1 = right ? x1 : x0 + 0.45 * (x1 - x0);
    const double by0 = top ? y1 - 0.3 * (y1 - y0) : y0, by1 = top ? y1 : y0 + 0.3 * (y1 - y0);
    const auto n =
        static_cast<std::size_t>(std::count_if(points.begin(), points.end(), [&](const PointEn& p) {
          return p.e_m >= bx0 && p.e_m <= bx1 && p.n_m >= by0 && p.n_m <= by1;
        }));
    if (n < fewest) {
      fewest = n;
      best = c;
    }
  }
  return best;
}

}  // namespace

PlotFiles PlotPlan(const Departure& d, const std::string& out_dir, const PlotOptions& o) {
  return plot::RenderBoth(out_dir, "plan", o, [&] {
    Range e, n;
    for (const auto& p : d.runway_enu_m) e.Add(p.e_m), n.Add(p.n_m);
    for (const auto& p : d.climb_area_enu_m) e.Add(p.e_m), n.Add(p.n_m);
    for (const auto& p : d.obstacles) e.Add(p.e_m), n.Add(p.n_m);
    for (const auto& s : d.profile) e.Add(s.e_m), n.Add(s.n_m);
    for (const auto& s : d.truth_profile) e.Add(s.e_m), n.Add(s.n_m);
    e = e.Padded(0.04, 50);
    n = n.Padded(0.04, 50);

    // Equal scales: widen the narrower range to the viewport's aspect.
    StandardViewport();
    PLFLT vx0, vx1, vy0, vy1, sx0, sx1, sy0, sy1;
    plgvpd(&vx0, &vx1, &vy0, &vy1);
    plgspa(&sx0, &sx1, &sy0, &sy1);
    const double vw_mm = (vx1 - vx0) * (sx1 - sx0), vh_mm = (vy1 - vy0) * (sy1 - sy0);
    const double scale = std::max((e.hi - e.lo) / vw_mm, (n.hi - n.lo) / vh_mm);  // m per mm
    const double ec = 0.5 * (e.lo + e.hi), nc = 0.5 * (n.lo + n.hi);
    e = {ec - 0.5 * scale * vw_mm, ec + 0.5 * scale * vw_mm};
    n = {nc - 0.5 * scale * vh_mm, nc + 0.5 * scale * vh_mm};
    Axes(e.lo, e.hi, n.lo, n.hi, "East (m)", "North (m)", "Plan view: " + Title(d));

    std::vector<LegendEntry> legend;
    if (d.climb_area_enu_m.size() >= 3) {
      std::vector<PLFLT> x, y;
      for (const auto& p : d.climb_area_enu_m) x.push_back(p.e_m), y.push_back(p.n_m);
      plcol0(plot::kArea);
      plfill(static_cast<PLINT>(x.size()), x.data(), y.data());
      x.push_back(x.front());
      y.push_back(y.front());
      Line(plot::kTurn, 1, 1.4);
      plline(static_cast<PLINT>(x.size()), x.data(), y.data());
      legend.push_back({"initial climb area", LegendEntry::kBox, plot::kArea, 1, 1, ""});
    }
    if (d.runway_enu_m.size() == 2) {
      const auto& a = d.runway_enu_m[0];
      const auto& b = d.runway_enu_m[1];
      Line(plot::kRunway, 1, 7.0);
      pljoin(a.e_m, a.n_m, b.e_m, b.n_m);
      plcol0(plot::kInk);
      plschr(0, 0.85);
      const double off = 0.012 * (e.hi - e.lo);
      plptex(b.e_m + off, b.n_m, 1, 0, 0, "DER");
      plptex(a.e_m + off, a.n_m, 1, 0, 0, "start");
      plschr(0, 1.05);
      legend.push_back({"runway " + d.runway, LegendEntry::kLine, plot::kRunway, 1, 7.0, ""});
    }
    const auto track_line = [&](const std::vector<ProfileSample>& s, int color, int style,
                                double width) {
      std::vector<double> x, y;
      for (const auto& p : s) x.push_back(p.e_m), y.push_back(p.n_m);
      Line(color, style, width);
      Polyline(x, y);
    };
    if (!d.truth_profile.empty()) {
      track_line(d.truth_profile, plot::kTruth, 2, 2.0);
      legend.push_back({"truth (GPS)", LegendEntry::kLine, plot::kTruth, 2, 2.0, ""});
    }
    track_line(d.profile, plot::kTrack, 1, 2.4);
    legend.push_back({"track (camera)", LegendEntry::kLine, plot::kTrack, 1, 2.4, ""});
    if (!d.obstacles.empty()) {
      plcol0(plot::kObstacle);
      plschr(0, 0.8);
      for (const auto& ob : d.obstacles) {
        const PLFLT x = ob.e_m, y = ob.n_m;
        plstring(1, &x, &y, "▲");
        plptex(x + 0.012 * (e.hi - e.lo), y, 1, 0, 0,
               plot::Text(fmt::format("{} {:.0f} ft", ob.name, Ft(ob.height_m))).c_str());
      }
      plschr(0, 1.05);
      legend.push_back(
          {"obstacle (height above DER)", LegendEntry::kSymbol, plot::kObstacle, 1, 1, "▲"});
    }
    pllsty(1);
    std::vector<PointEn> drawn = d.climb_area_enu_m;
    for (const auto& p : d.runway_enu_m) drawn.push_back(p);
    for (const auto& p : d.obstacles) drawn.push_back({p.e_m, p.n_m});
    for (const auto* track : {&d.profile, &d.truth_profile})
      for (const auto& p : *track) drawn.push_back({p.e_m, p.n_m});
    // The climb area's edges too, not only its corners.
    const auto& area = d.climb_area_enu_m;
    for (std::size_t i = 0; i < area.size(); ++i)
      for (int k = 1; k < 20; ++k) {
        const auto& a = area[i];
        const auto& b = area[(i + 1) % area.size()];
        drawn.push_back({a.e_m + (b.e_m - a.e_m) * k / 20, a.n_m + (b.n_m - a.n_m) * k / 20});
      }
    plot::Legend(legend, PL_POSITION_INSIDE | EmptiestCorner(drawn, e.lo, e.hi, n.lo, n.hi));
  });
}

PlotFiles PlotProfile(const Departure& d, const std::string& out_dir, const PlotOptions& o) {
  return plot::RenderBoth(out_dir, "profile", o, [&] {
    const Profile p = ProfileFt(d.profile);
    const Profile t = ProfileFt(d.truth_profile);
    Range x, y;
    for (std::size_t i = 0; i < p.x_nm.size(); ++i) {
      x.Add(p.x_nm[i]);
      y.Add(p.lo_ft[i]);
      y.Add(p.hi_ft[i]);
    }
    for (std::size_t i = 0; i < t.x_nm.size(); ++i) x.Add(t.x_nm[i]), y.Add(t.h_ft[i]);
    x.Add(0);
    y.Add(0);
    const Criteria& c = d.criteria;
    if (std::isfinite(c.min_turn_height_m)) y.Add(Ft(c.min_turn_height_m));
    for (const auto& ob : d.obstacles)
      if (std::isfinite(ob.along_m) && ob.along_m >= x.lo * kMetresPerNm &&
          ob.along_m <= x.hi * kMetresPerNm)
        y.Add(Ft(ob.height_m));
    const Range xr = x.Padded(0.02, 0.05);
    // The criteria lines are drawn to the right edge; keep them on the page.
    if (std::isfinite(c.gradient_origin_m) && std::isfinite(c.min_gradient))
      y.Add(Ft(c.gradient_origin_m + c.min_gradient * xr.hi * kMetresPerNm));
    if (std::isfinite(c.surface_origin_m) && std::isfinite(c.surface_gradient))
      y.Add(Ft(c.surface_origin_m + c.surface_gradient * xr.hi * kMetresPerNm));
    const Range yr = {y.lo - 0.03 * (y.hi - y.lo) - 20, y.hi + 0.06 * (y.hi - y.lo)};

    StandardViewport();
    Axes(xr.lo, xr.hi, yr.lo, yr.hi, "Track distance from the DER (NM)",
         "Height above the DER (ft)", "Profile: " + Title(d));
    std::vector<LegendEntry> legend;
    plcol0(plot::kBand);
    Band(p);
    legend.push_back({"track ±3σ", LegendEntry::kBox, plot::kBand, 1, 1, ""});
    CriteriaLines(c, xr.lo, xr.hi, legend);
    DerLine(xr.lo, xr.hi, yr.lo, yr.hi);
    if (std::isfinite(c.der_crossing_height_m)) {
      const PLFLT x0 = 0, y0 = Ft(c.der_crossing_height_m);
      plcol0(plot::kSurface);
      plstring(1, &x0, &y0, "◆");
      legend.push_back({fmt::format("min DER crossing height ({:.0f} ft)", y0),
                        LegendEntry::kSymbol, plot::kSurface, 1, 1, "◆"});
    }
    if (!t.x_nm.empty()) {
      Line(plot::kTruth, 2, 2.0);
      Polyline(t.x_nm, t.h_ft);
      legend.push_back({"truth (GPS)", LegendEntry::kLine, plot::kTruth, 2, 2.0, ""});
    }
    Line(plot::kTrack, 1, 2.4);
    Polyline(p.x_nm, p.h_ft);
    legend.push_back({"track (camera)", LegendEntry::kLine, plot::kTrack, 1, 2.4, ""});
    bool any_obstacle = false;
    plschr(0, 0.8);
    for (const auto& ob : d.obstacles) {
      const PLFLT ox = Nm(ob.along_m), oy = Ft(ob.height_m);
      if (!std::isfinite(ox) || ox < xr.lo || ox > xr.hi) continue;
      Line(plot::kObstacle, 1, 2.0);
      pljoin(ox, 0, ox, oy);
      plstring(1, &ox, &oy, "▲");
      plptex(ox + 0.008 * (xr.hi - xr.lo), oy, 1, 0, 0,
             plot::Text(fmt::format("{} {:.0f} ft", ob.name, oy)).c_str());
      any_obstacle = true;
    }
    if (any_obstacle)
      legend.push_back({"obstacle", LegendEntry::kSymbol, plot::kObstacle, 1, 1, "▲"});
    // Where each failed figure was decided.
    bool any_failed = false;
    for (const auto& f : d.figures) {
      if (f.verdict != "fail" || !std::isfinite(f.at_along_m) || !std::isfinite(f.at_height_m))
        continue;
      const PLFLT fx = Nm(f.at_along_m), fy = Ft(f.at_height_m);
      plcol0(plot::kFail);
      plstring(1, &fx, &fy, "✖");
      plptex(fx + 0.01 * (xr.hi - xr.lo), fy - 0.012 * (yr.hi - yr.lo), 1, 0, 0,
             plot::Text(f.key).c_str());
      any_failed = true;
    }
    plschr(0, 1.05);
    if (any_failed)
      legend.push_back(
          {"failed figure (where decided)", LegendEntry::kSymbol, plot::kFail, 1, 1, "✖"});
    pllsty(1);
    plot::Legend(legend, PL_POSITION_INSIDE | PL_POSITION_TOP | PL_POSITION_LEFT);
  });
}

PlotFiles PlotDayProfiles(const std::string& day, const std::vector<const Departure*>& departures,
                          const std::string& out_dir, const PlotOptions& o) {
  return plot::RenderBoth(out_dir, "profiles_" + SafeName(day), o, [&] {
    Range x, y;
    std::vector<Profile> profiles;
    for (const Departure* d : departures) {
      profiles.push_back(ProfileFt(d->profile));
      for (std::size_t i = 0; i < profiles.back().x_nm.size(); ++i)
        x.Add(profiles.back().x_nm[i]), y.Add(profiles.back().h_ft[i]);
    }
    x.Add(0);
    y.Add(0);
    const Range xr = x.Padded(0.02, 0.05);
    const Range yr = {y.lo - 0.03 * (y.hi - y.lo) - 20, y.hi + 0.06 * (y.hi - y.lo)};
    StandardViewport();
    Axes(xr.lo, xr.hi, yr.lo, yr.hi, "Track distance from the DER (NM)",
         "Height above the DER (ft)",
         fmt::format("Departure profiles of {} ({} departure{})", day, departures.size(),
                     departures.size() == 1 ? "" : "s"));
    std::vector<LegendEntry> legend;
    if (!departures.empty()) CriteriaLines(departures.front()->criteria, xr.lo, xr.hi, legend);
    DerLine(xr.lo, xr.hi, yr.lo, yr.hi);
    constexpr std::size_t kMaxLegend = 12;
    for (std::size_t i = 0; i < departures.size(); ++i) {
      const int color = plot::kFirstSeries + static_cast<int>(i % plot::kSeriesCount);
      const int style = 1 + static_cast<int>((i / plot::kSeriesCount) % 4);
      Line(color, style, 2.0);
      Polyline(profiles[i].x_nm, profiles[i].h_ft);
      if (i < kMaxLegend) {
        const Departure& d = *departures[i];
        const std::string time = d.first_utc.size() >= 19 ? d.first_utc.substr(11, 8) : "";
        legend.push_back({fmt::format("{} {} {}", d.id, time, VerdictText(d.verdict)),
                          LegendEntry::kLine, color, style, 2.0, ""});
      }
    }
    if (departures.size() > kMaxLegend)
      legend.push_back(
          plot::TextEntry(fmt::format("… and {} more", departures.size() - kMaxLegend)));
    pllsty(1);
    plot::Legend(legend, PL_POSITION_INSIDE | PL_POSITION_TOP | PL_POSITION_LEFT);
  });
}

PlotFiles PlotMarginHistogram(const std::string& key,
                              const std::vector<const Departure*>& departures,
                              const std::string& out_dir, const PlotOptions& o) {
  std::vector<double> margins;
  std::string label = key, unit;
  for (const Departure* d : departures) {
    const Figure* f = d->FindFigure(key);
    if (f == nullptr) continue;
    if (label == key && !f->label.empty()) label = f->label;
    if (unit.empty()) unit = f->unit;
    if (std::isfinite(f->margin)) margins.push_back(f->margin);
  }
  return plot::RenderBoth(out_dir, "margin_" + SafeName(key), o, [&] {
    Range r;
    for (double m : margins) r.Add(m);
    r.Add(0);  // the limit is always on the page
    const int n = static_cast<int>(margins.size());
    const int bins = std::clamp(static_cast<int>(std::ceil(std::sqrt(n) * 2)), 6, 30);
    // Bins of equal width with an edge at 0, so no bar straddles the limit.
    const Range span = r.Padded(0.02, 1e-3);
    const double width = (span.hi - span.lo) / bins;
    const double lo = std::floor(span.lo / width) * width;
    const int nbins = std::max(1, static_cast<int>(std::ceil((span.hi - lo) / width - 1e-9)));
    const Range xr = {lo, lo + nbins * width};
    std::vector<int> counts(nbins, 0);
    for (double m : margins)
      counts[std::clamp(static_cast<int>(std::floor((m - xr.lo) / width)), 0, nbins - 1)]++;
    const int top = std::max(1, *std::max_element(counts.begin(), counts.end()));
    const std::string unit_text = unit.empty() ? "" : " (" + unit + ")";
    StandardViewport();
    plwind(xr.lo, xr.hi, 0, top * 1.15);
    Line(plot::kGrid, 1, 0.8);
    plbox("g", 0, 0, "g", top <= 10 ? 1 : 0, 0);
    for (int b = 0; b < nbins; ++b) {
      if (counts[b] == 0) continue;
      const double x0 = xr.lo + b * width, x1 = x0 + width;
      const PLFLT bx[] = {x0, x0, x1, x1}, by[] = {0, double(counts[b]), double(counts[b]), 0};
      plcol0(0.5 * (x0 + x1) < 0 ? plot::kFail : plot::kPass);
      plfill(4, bx, by);
      Line(plot::kInk, 1, 1.0);
      plline(4, bx, by);
    }
    Line(plot::kInk, 1, 2.0);
    pljoin(0, 0, 0, top * 1.15);
    plptex(0.01 * (xr.hi - xr.lo), top * 1.1, 1, 0, 0, "limit");
    Line(plot::kInk, 1, 1.2);
    plbox("bcnst", 0, 0, "bcnstv", top <= 10 ? 1 : 0, 0);
    pllab(plot::Text("Margin to the limit" + unit_text + ", negative fails").c_str(), "Departures",
          plot::Text(fmt::format("Margin of {} over {} departure{}", label, n, n == 1 ? "" : "s"))
              .c_str());
    std::vector<LegendEntry> legend = {
        {"margin ≥ 0 (passes)", LegendEntry::kBox, plot::kPass, 1, 1, ""},
        {"margin < 0 (fails)", LegendEntry::kBox, plot::kFail, 1, 1, ""}};
    if (n > 0) {
      double mean = 0;
      for (double m : margins) mean += m;
      mean /= n;
      const auto [mn, mx] = std::minmax_element(margins.begin(), margins.end());
      const auto failing =
          std::count_if(margins.begin(), margins.end(), [](double m) { return m < 0; });
      legend.push_back(plot::TextEntry(fmt::format("n = {}, {} below 0", n, failing)));
      legend.push_back(plot::TextEntry(fmt::format("min {:.4g}, mean {:.4g}, max {:.4g}{}", *mn,
                                                   mean, *mx, unit.empty() ? "" : " " + unit)));
    } else {
      legend.push_back(plot::TextEntry("no departure has this margin"));
    }
    plot::Legend(legend, PL_POSITION_INSIDE | PL_POSITION_TOP | PL_POSITION_LEFT);
  });
}

}  // namespace deptrack::report
