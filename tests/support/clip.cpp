#include "support/clip.hpp"

#include "deptrack/sim/render.hpp"

namespace deptrack::testing {

DepartureClip::DepartureClip(double seconds, double clock_offset_s) {
  sim::ScenarioOptions so;
  so.clock_offset_s = clock_offset_s;
  scenario = sim::MakeScenario(site, so);
  std::vector<std::unique_ptr<camera::Camera>> cams;
  for (auto cal : scenario.true_cameras) {
    cal.fit.clock_offset_s = clock_offset_s;
    cams.push_back(cal.MakeCamera());
    cals.push_back(cal);
  }
  // From the first instant the aircraft is well inside both images.
  for (const auto& s : scenario.departure.states) {
    bool inside = true;
    for (size_t i = 0; i < cams.size(); ++i) {
      const auto px = cams[i]->Project(s.p_enu_m);
      const auto& im = cals[i].image;
      inside = inside && px && px->x() > 40 && px->x() < im.width - 40 && px->y() > 40 &&
               px->y() < im.height - 40;
    }
    if (inside) {
      t_start = s.t;
      break;
    }
  }
  for (size_t i = 0; i < cams.size(); ++i) {
    sim::VideoOptions vo;
    vo.frame_rate_hz = 15.0;
    vo.first_frame_t = t_start + FromSeconds(0.017 * static_cast<double>(i));
    vo.duration_s = seconds;
    vo.clock_offset_s = clock_offset_s;
    vo.render = scenario.departure_render[i];
    vo.seed = 7 + i;
    const std::string path = (dir.path() / (cals[i].name + ".avi")).string();
    sim::RenderVideo(*cams[i], cals[i].image, scenario.departure.states,
                     scenario.departure_aircraft, vo, path);
    videos.push_back(path);
  }
}

}  // namespace deptrack::testing
