#include "support/nominal.hpp"

#include "deptrack/plan/plan.hpp"
#include "support/support.hpp"

namespace deptrack::testing {

NominalDeparture::NominalDeparture()
    : site(site::LoadSite(RepoPath("config/kokc_17r.toml"))),
      master(plan::MakeNominalCamera(site, "master")),
      remote(plan::MakeNominalCamera(site, "remote")),
      image(plan::NominalImageSize(site, "master")) {
  sim::DepartureOptions o;
  o.t0 = FromSeconds(1.7e9);
  o.rate_hz = 60;
  o.duration_s = 90;
  o.rotate_speed_mps = 70;
  o.climb_speed_mps = 80;
  o.climb_gradient = 0.06;
  o.jitter_accel_mps2 = 0.05;
  states = sim::SimulateDeparture(site.Runway(), o);
  for (const auto& s : states) {
    const auto a = master.Project(s.p_enu_m), b = remote.Project(s.p_enu_m);
    // From lift-off, when the aircraft rises into both images.
    if (a && b && image.Contains(*a - Eigen::Vector2d(0, 10)) &&
        image.Contains(*b - Eigen::Vector2d(0, 10)) && image.Contains(*a) && image.Contains(*b)) {
      t_begin = s.t;
      break;
    }
  }
}

}  // namespace deptrack::testing
