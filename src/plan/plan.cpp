#include "deptrack/plan/plan.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "deptrack/core/error.hpp"
#include "deptrack/triangulate/triangulate.hpp"

namespace deptrack::plan {
namespace {

constexpr double kDegPerRad = 180.0 / std::numbers::pi;
constexpr double kRadPerDeg = std::numbers::pi / 180.0;
constexpr double kMaxOffAxisRad = 45.0 * kRadPerDeg;

Eigen::Vector3d CameraCentreEnu(const site::Site& site, const site::CameraInstall& cam) {
  const geo::LocalFrame frame = site.Frame();
  return frame.EnuFromLla(site.Point(cam.point).lla) + Eigen::Vector3d(0, 0, cam.mount_height_m);
}

// Yaw and pitch (roll 0) that put the world direction `d_enu` at the
// normalised image coordinates (a, b) = ((u - cx)/f, (v - cy)/f).
//
// The camera ray r = (a, b, 1) maps by `base` to (E, N, U) = (a, 1, -b),
// Rx(pitch) lifts its elevation in the N-U plane to e = pitch - atan(b)
// (length ρ = sqrt(1 + b²)), and Rz(-yaw) adds yaw to its azimuth.
camera::Attitude AttitudePuttingDirectionAt(const Eigen::Vector3d& d_enu, double a, double b) {
  const double az = std::atan2(d_enu.x(), d_enu.y());
  const double el = std::atan2(d_enu.z(), d_enu.head<2>().norm());
  const double rho = std::sqrt(1.0 + b * b);
  const double r = std::sqrt(a * a + rho * rho);
  const double e = std::asin(std::clamp(r * std::sin(el) / rho, -1.0, 1.0));
  camera::Attitude att;
  att.pitch_deg = (e + std::atan(b)) * kDegPerRad;
  att.yaw_deg = (az - std::atan2(a, rho * std::cos(e))) * kDegPerRad;
  att.roll_deg = 0.0;
  return att;
}

// Horizontal toe-in of a camera: angle from the departure direction to the
// axis, positive toward the centreline.
double ToeInDeg(const camera::Pinhole& cam, const geo::RunwayFrame& runway, double cross_m) {
  const Eigen::Vector3d axis = cam.world_from_camera().col(2);
  const Eigen::Vector3d along = runway.along_unit_enu();
  const Eigen::Vector3d right = runway.right_unit_enu();
  const double angle_right = std::atan2(axis.dot(right), axis.dot(along)) * kDegPerRad;
  return cross_m > 0 ? -angle_right : angle_right;  // a right-side box toes in to the left
}

// d(along, cross, height)/d(E, N, U) by central differences (the runway
// frame's height follows the ellipsoid, so it is not a pure rotation).
Eigen::Matrix3d RunwayFromEnuJacobian(const geo::RunwayFrame& runway, const Eigen::Vector3d& p) {
  Eigen::Matrix3d j;
  constexpr double kStepM = 0.5;
  for (int k = 0; k < 3; ++k) {
    Eigen::Vector3d dp = Eigen::Vector3d::Zero();
    dp(k) = kStepM;
    const geo::RunwayCoords a = runway.FromEnu(p + dp), b = runway.FromEnu(p - dp);
    j.col(k) =
        Eigen::Vector3d(a.along_m - b.along_m, a.cross_m - b.cross_m, a.height_m - b.height_m) /
        (2 * kStepM);
  }
  return j;
}

std::vector<double> Grid(double lo, double hi, double step) {
  std::vector<double> g;
  const int n = static_cast<int>(std::floor((hi - lo) / step + 1e-9));
  for (int i = 0; i <= n; ++i) g.push_back(lo + i * step);
  return g;
}

// Which cameras see p inside their image; `columns_only` ignores rows.
std::vector<bool> Seen(const std::vector<PlannedCamera>& cams, const Eigen::Vector3d& p,
                       bool columns_only) {
  std::vector<bool> seen;
  for (const PlannedCamera& c : cams) {
    const auto uv = c.camera.Project(p);
    bool in = uv.has_value();
    if (in && columns_only) {
      in = uv->x() >= -0.5 && uv->x() < c.image.width - 0.5;
    } else if (in) {
      in = c.image.Contains(*uv);
    }
    seen.push_back(in);
  }
  return seen;
}

bool All(const std::vector<bool>& v) {
  return !v.empty() && std::all_of(v.begin(), v.end(), [](bool b) { return b; });
}

Overlap FindOverlap(const Plan& plan, const geo::RunwayFrame& runway, double height_m,
                    double cross_m, bool horizontal_only) {
  Overlap o;
  o.height_m = height_m;
  o.cross_m = cross_m;
  o.horizontal_only = horizontal_only;
  const PlanOptions& opt = plan.options;
  bool open = false;
  double start = 0, last = 0;
  for (const double r : Grid(opt.range_min_m, opt.range_max_m, opt.overlap_step_m)) {
    const Eigen::Vector3d p =
        runway.EnuFromRunway({plan.boxes_along_m + r, cross_m, horizontal_only ? 0.0 : height_m});
    const bool all = All(Seen(plan.cameras, p, horizontal_only));
    if (all && !open) {
      open = true;
      start = r;
    }
    if (!all && open) {
      open = false;
      o.intervals_m.emplace_back(start, last);
    }
    if (all) last = r;
  }
  if (open) o.intervals_m.emplace_back(start, last);
  return o;
}

std::string Intervals(const Overlap& o) {
  if (o.intervals_m.empty()) return "none";
  std::string s;
  for (const auto& [a, b] : o.intervals_m) {
    s += fmt::format("{}{:.0f}–{:.0f} m", s.empty() ? "" : ", ", a, b);
  }
  return s;
}

}  // namespace

std::string PlanOptions::Validate() const {
  // Valid ranges (README "Valid ranges"); NaN fails every comparison.
  auto in = [](double v, double lo, double hi) { return v >= lo && v <= hi; };
  if (!in(range_min_m, kMinRangeM, kMaxRangeM) || !in(range_max_m, kMinRangeM, kMaxRangeM)) {
    return fmt::format("range_min_m = {} and range_max_m = {} must be in [{}, {}] m", range_min_m,
                       range_max_m, kMinRangeM, kMaxRangeM);
  }
  if (!(range_max_m >= range_min_m)) return "range_max_m must not be below range_min_m";
  if (!in(range_step_m, kMinRangeStepM, kMaxRangeStepM)) {
    return fmt::format("range_step_m = {} must be in [{}, {}] m", range_step_m, kMinRangeStepM,
                       kMaxRangeStepM);
  }
  if (!in(overlap_step_m, 0.1, 1000)) {
    return fmt::format("overlap_step_m = {} must be in [0.1, 1000] m", overlap_step_m);
  }
  if (heights_m.empty()) return "heights_m must not be empty";
  if (heights_m.size() > kMaxListSize) {
    return fmt::format("heights_m: at most {} heights, not {}", kMaxListSize, heights_m.size());
  }
  for (size_t i = 0; i < heights_m.size(); ++i) {
    if (!in(heights_m[i], kMinHeightM, kMaxHeightM)) {
      return fmt::format("heights_m element {} = {} must be in [{}, {}] m above the runway", i + 1,
                         heights_m[i], kMinHeightM, kMaxHeightM);
    }
  }
  if (cross_m.empty()) return "cross_m must not be empty";
  if (cross_m.size() > kMaxListSize) {
    return fmt::format("cross_m: at most {} offsets, not {}", kMaxListSize, cross_m.size());
  }
  for (size_t i = 0; i < cross_m.size(); ++i) {
    if (!in(cross_m[i], -kMaxCrossM, kMaxCrossM)) {
      return fmt::format("cross_m element {} = {} must be within ±{} m of the centreline", i + 1,
                         cross_m[i], kMaxCrossM);
    }
  }
  // The work is bounded: grid cells (a Cramér-Rao bound each) and overlap
  // samples (a projection per camera each).
  const double n_ranges = std::floor((range_max_m - range_min_m) / range_step_m) + 1;
  const double n_lines = static_cast<double>(heights_m.size() * cross_m.size());
  if (n_ranges * n_lines > kMaxCells) {
    return fmt::format(
        "the grid would have {:.0f} cells (ranges × heights_m × cross_m); at most "
        "{:.0f}: use a coarser range_step_m or fewer heights or offsets",
        n_ranges * n_lines, kMaxCells);
  }
  const double n_samples = std::floor((range_max_m - range_min_m) / overlap_step_m) + 1;
  if (n_samples * (n_lines + 1) > kMaxOverlapSamples) {
    return fmt::format(
        "the overlap search would take {:.0f} samples; at most {:.0f}: use a "
        "coarser overlap_step_m",
        n_samples * (n_lines + 1), kMaxOverlapSamples);
  }
  if (overrides.focal_mm &&
      !in(*overrides.focal_mm, site::limits::kFocalLengthMinMm, site::limits::kFocalLengthMaxMm)) {
    return fmt::format("focal_mm = {} must be in [{}, {}] mm", *overrides.focal_mm,
                       site::limits::kFocalLengthMinMm, site::limits::kFocalLengthMaxMm);
  }
  if (overrides.toe_in_deg && !(*overrides.toe_in_deg > 0 && *overrides.toe_in_deg < 90)) {
    return "toe_in_deg must be in (0, 90) degrees";
  }
  if (!cameras.empty() && cameras.size() < 2) return "cameras: plan at least two cameras";
  return {};
}

camera::ImageSize NominalImageSize(const site::Site& site, const std::string& name) {
  const site::CameraInstall& c = site.Camera(name);
  return {c.image_width, c.image_height};
}

camera::Pinhole MakeNominalCamera(const site::Site& site, const std::string& name,
                                  const NominalOverrides& overrides) {
  try {
    const site::CameraInstall& c = site.Camera(name);
    const geo::LocalFrame frame = site.Frame();
    const geo::RunwayFrame runway = site.Runway();
    camera::PinholeParams p;
    p.position_enu_m = CameraCentreEnu(site, c);
    const double focal_mm = overrides.focal_mm.value_or(c.focal_length_mm);
    if (!(focal_mm > 0 && c.pixel_pitch_um > 0)) {
      throw ConfigError(fmt::format(
          "{}: camera '{}': focal length and pixel pitch must be positive", site.source, name));
    }
    p.focal_px = focal_mm * 1000.0 / c.pixel_pitch_um;
    p.principal_point_px = {(c.image_width - 1) / 2.0, (c.image_height - 1) / 2.0};
    const double aim_u = c.aim_u_px < 0 ? p.principal_point_px.x() : c.aim_u_px;
    const double aim_v = c.aim_v_px < 0 ? p.principal_point_px.y() : c.aim_v_px;

    Eigen::Vector3d aim_enu;
    if (overrides.toe_in_deg) {
      const geo::RunwayCoords cam_rw = runway.FromEnu(p.position_enu_m);
      const double aim_height =
          c.aim_point.empty()
              ? 0.0
              : runway.FromEnu(frame.EnuFromLla(site.Point(c.aim_point).lla)).height_m;
      const double ahead = std::abs(cam_rw.cross_m) / std::tan(*overrides.toe_in_deg * kRadPerDeg);
      aim_enu = runway.EnuFromRunway({cam_rw.along_m + ahead, 0.0, aim_height});
    } else if (!c.aim_point.empty()) {
      aim_enu = frame.EnuFromLla(site.Point(c.aim_point).lla);
    } else {
      throw ConfigError(
          fmt::format("{}: camera '{}' has no aim_point; give a toe-in to aim it at the centreline",
                      site.source, name));
    }
    p.attitude = AttitudePuttingDirectionAt(aim_enu - p.position_enu_m,
                                            (aim_u - p.principal_point_px.x()) / p.focal_px,
                                            (aim_v - p.principal_point_px.y()) / p.focal_px);
    return camera::Pinhole(p);
  } catch (const ConfigError&) {
    throw;
  } catch (const InputError& e) {
    throw ConfigError(e.what());  // unknown camera or point in the site
  }
}

const PlanCell* Plan::Cell(double range_m, double height_m, double cross_m) const {
  for (const PlanCell& c : cells) {
    if (c.range_m == range_m && c.height_m == height_m && c.cross_m == cross_m) return &c;
  }
  return nullptr;
}

Plan MakePlan(const site::Site& site, const PlanOptions& options) {
  if (const std::string msg = options.Validate(); !msg.empty()) {
    throw ConfigError("plan options: " + msg);
  }
  Plan plan;
  plan.site_name = site.name;
  plan.options = options;
  std::vector<std::string> names = options.cameras;
  if (names.empty()) {
    if (site.cameras.size() < 2) {
      throw ConfigError(site.source + ": the planner needs at least two cameras in the site");
    }
    names = {site.cameras[0].name, site.cameras[1].name};
  }
  const geo::RunwayFrame runway = site.Runway();
  for (const std::string& n : names) {
    PlannedCamera pc{n,
                     MakeNominalCamera(site, n, options.overrides),
                     NominalImageSize(site, n),
                     site.Camera(n).pixel_noise_px,
                     0.0,
                     0.0};
    pc.cross_m = runway.FromEnu(pc.camera.Center()).cross_m;
    pc.toe_in_deg = ToeInDeg(pc.camera, runway, pc.cross_m);
    plan.cameras.push_back(std::move(pc));
  }
  plan.baseline_m = (plan.cameras[0].camera.Center() - plan.cameras[1].camera.Center()).norm();
  for (const PlannedCamera& c : plan.cameras) {
    plan.boxes_along_m += runway.FromEnu(c.camera.Center()).along_m / plan.cameras.size();
  }

  std::vector<const camera::Camera*> cams;
  std::vector<double> sigmas;
  for (const PlannedCamera& c : plan.cameras) {
    cams.push_back(&c.camera);
    sigmas.push_back(c.pixel_noise_px);
  }
  for (const double h : options.heights_m) {
    for (const double x : options.cross_m) {
      for (const double r : Grid(options.range_min_m, options.range_max_m, options.range_step_m)) {
        PlanCell cell;
        cell.range_m = r;
        cell.cross_m = x;
        cell.height_m = h;
        cell.along_m = plan.boxes_along_m + r;
        cell.p_enu_m = runway.EnuFromRunway({cell.along_m, x, h});
        cell.in_image = Seen(plan.cameras, cell.p_enu_m, false);
        cell.all_see = All(cell.in_image);
        // A pinhole cannot see 45° off its axis: no meaningful bound there.
        const bool viewable =
            std::all_of(plan.cameras.begin(), plan.cameras.end(), [&](const PlannedCamera& c) {
              const Eigen::Vector3d los = (cell.p_enu_m - c.camera.Center()).normalized();
              return los.dot(c.camera.world_from_camera().col(2)) > std::cos(kMaxOffAxisRad);
            });
        const auto crb =
            viewable ? triangulate::CramerRaoCovariance(cams, cell.p_enu_m, sigmas) : std::nullopt;
        if (crb) {
          const Eigen::Matrix3d j = RunwayFromEnuJacobian(runway, cell.p_enu_m);
          const Eigen::Matrix3d cov = j * *crb * j.transpose();
          cell.has_bound = true;
          cell.sigma_along_m = std::sqrt(cov(0, 0));
          cell.sigma_cross_m = std::sqrt(cov(1, 1));
          cell.sigma_height_m = std::sqrt(cov(2, 2));
          for (size_t a = 0; a < cams.size(); ++a) {
            for (size_t b = a + 1; b < cams.size(); ++b) {
              const Eigen::Vector3d da = cell.p_enu_m - cams[a]->Center();
              const Eigen::Vector3d db = cell.p_enu_m - cams[b]->Center();
              cell.intersection_angle_deg =
                  std::max(cell.intersection_angle_deg,
                           std::atan2(da.cross(db).norm(), da.dot(db)) * kDegPerRad);
            }
          }
        }
        plan.cells.push_back(std::move(cell));
      }
    }
  }
  plan.overlaps.push_back(FindOverlap(plan, runway, 0.0, 0.0, true));
  for (const double h : options.heights_m) {
    for (const double x : options.cross_m) {
      plan.overlaps.push_back(FindOverlap(plan, runway, h, x, false));
    }
  }
  return plan;
}

std::string FormatPlan(const Plan& plan) {
  const PlanOptions& opt = plan.options;
  std::string s =
      fmt::format("Installation plan for {}\n\nCameras (nominal models):\n", plan.site_name);
  s += fmt::format("  {:<8} {:>9} {:>9} {:>7}  {:>8} {:>7}  {:>8} {:>7}  {:>7}  {:>8}  {:>5}  {}\n",
                   "camera", "E_m", "N_m", "U_m", "yaw_deg", "pitch", "focal_px", "hfov", "toe_in",
                   "cross_m", "σ_px", "rows see elevations (centre column)");
  for (const PlannedCamera& c : plan.cameras) {
    const camera::PinholeParams& p = c.camera.params();
    const double hfov = 2 * std::atan(c.image.width / 2.0 / p.focal_px) * kDegPerRad;
    const auto elevation = [&](double v_px) {
      const Eigen::Vector3d d =
          c.camera.BackProject({p.principal_point_px.x(), v_px}).direction_enu;
      return std::asin(d.z()) * kDegPerRad;
    };
    s += fmt::format(
        "  {:<8} {:>9.2f} {:>9.2f} {:>7.2f}  {:>8.3f} {:>7.3f}  {:>8.1f} {:>6.2f}°  {:>6.3f}°  "
        "{:>8.1f}  {:>5.2f}  {:+.2f}° (bottom) to {:+.2f}° (top)\n",
        c.name, p.position_enu_m.x(), p.position_enu_m.y(), p.position_enu_m.z(),
        p.attitude.yaw_deg, p.attitude.pitch_deg, p.focal_px, hfov, c.toe_in_deg, c.cross_m,
        c.pixel_noise_px, elevation(c.image.height - 0.5), elevation(-0.5));
  }
  s += fmt::format(
      "Baseline {:.2f} m. Range = along-track distance from the boxes (along_m {:.1f} m from the "
      "DER);\nheight = above the runway (DER ellipsoidal height); cross = right of the "
      "centreline.\n\n",
      plan.baseline_m, plan.boxes_along_m);

  s += "Stereo overlap (ranges where every camera's image contains the point):\n";
  s += fmt::format("  centreline, image columns only (rows ignored, at height 0): {}\n",
                   Intervals(plan.overlaps.front()));
  s += fmt::format("  {:>8}", "height_m");
  for (const double x : opt.cross_m)
    s += fmt::format("  {:<24}", fmt::format("cross {:+.0f} m", x));
  s += "\n";
  size_t k = 1;
  for (const double h : opt.heights_m) {
    s += fmt::format("  {:>8.0f}", h);
    for (size_t i = 0; i < opt.cross_m.size(); ++i, ++k) {
      s += fmt::format("  {:<24}", Intervals(plan.overlaps[k]));
    }
    s += "\n";
  }

  const double x0 = opt.cross_m.front();
  const auto table = [&](const char* title, double PlanCell::*field) {
    s += fmt::format(
        "\nCramér-Rao {} (m) at cross {:+.0f} m, by range from the boxes (rows) and height above "
        "the runway (columns);\n'*' = inside every image, ' ' = outside an image (still "
        "computed), '-' = behind a camera or over 45° off its axis.\n",
        title, x0);
    s += fmt::format("  {:>8}", "range_m");
    for (const double h : opt.heights_m) s += fmt::format(" {:>10}", fmt::format("h={:.0f}", h));
    s += "\n";
    for (const double r : Grid(opt.range_min_m, opt.range_max_m, opt.range_step_m)) {
      s += fmt::format("  {:>8.0f}", r);
      for (const double h : opt.heights_m) {
        const PlanCell* c = plan.Cell(r, h, x0);
        if (c == nullptr || !c->has_bound) {
          s += fmt::format(" {:>10}", "-");
        } else {
          s += fmt::format(" {:>9.2f}{}", c->*field, c->all_see ? '*' : ' ');
        }
      }
      s += "\n";
    }
  };
  table("σ_along", &PlanCell::sigma_along_m);
  table("σ_cross", &PlanCell::sigma_cross_m);
  table("σ_height", &PlanCell::sigma_height_m);
  return s;
}

std::string PlanCsv(const Plan& plan) {
  std::string s =
      "range_m,along_m,cross_m,height_m,seen_by,all_see,sigma_along_m,sigma_cross_m,"
      "sigma_height_m,intersection_angle_deg\n";
  for (const PlanCell& c : plan.cells) {
    std::string seen;
    for (size_t i = 0; i < c.in_image.size(); ++i) {
      if (c.in_image[i]) seen += (seen.empty() ? "" : "+") + plan.cameras[i].name;
    }
    const auto num = [&](double v) {
      return c.has_bound ? fmt::format("{:.3f}", v) : std::string();
    };
    s += fmt::format("{:.1f},{:.1f},{:.1f},{:.1f},{},{},{},{},{},{}\n", c.range_m, c.along_m,
                     c.cross_m, c.height_m, seen, c.all_see ? 1 : 0, num(c.sigma_along_m),
                     num(c.sigma_cross_m), num(c.sigma_height_m),
                     c.has_bound ? fmt::format("{:.4f}", c.intersection_angle_deg) : "");
  }
  return s;
}

}  // namespace deptrack::plan
