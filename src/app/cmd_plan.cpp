// `deptrack plan`: what part of the departure corridor a site's cameras see
// in stereo, and the Cramér-Rao σ of a triangulated point there.
#include <fmt/core.h>

#include <fstream>
#include <memory>
#include <optional>

#include "app/checks.hpp"
#include "app/command.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"
#include "deptrack/plan/plan.hpp"
#include "deptrack/site/site.hpp"

namespace deptrack::app {
namespace {

struct Options {
  std::string site = std::string(DEPTRACK_SOURCE_DIR) + "/config/kokc_17r.toml";
  std::optional<double> focal_mm;
  std::optional<double> toe_in_deg;
  plan::PlanOptions plan;
  std::string csv;
};

const bool kRegistered = RegisterCommand(
    "plan", "Installation planner: stereo overlap and predicted σ along the departure corridor",
    [](CLI::App& sub) {
      auto o = std::make_shared<Options>();
      sub.add_option("--site", o->site, "Site file (TOML)")->capture_default_str();
      sub.add_option("--focal-mm", o->focal_mm, "Override every camera's lens focal length, mm")
          ->check(
              checks::Real(site::limits::kFocalLengthMinMm, site::limits::kFocalLengthMaxMm, "mm"));
      sub.add_option("--toe-in-deg", o->toe_in_deg,
                     "Override the aim: turn each axis this far from the runway direction toward "
                     "the centreline, degrees")
          ->check(checks::Real({0, 90, true, true}, "degrees"));
      sub.add_option("--range-max", o->plan.range_max_m, "Farthest range from the boxes, m")
          ->capture_default_str()
          ->check(checks::Real(0, plan::kMaxRangeM, "m"));
      sub.add_option("--range-step", o->plan.range_step_m, "Range step of the σ tables, m")
          ->capture_default_str()
          ->check(checks::Real(plan::kMinRangeStepM, plan::kMaxRangeStepM, "m"));
      checks::EachReal(sub.add_option("--heights", o->plan.heights_m, "Heights above the runway, m")
                           ->delimiter(','),
                       {plan::kMinHeightM, plan::kMaxHeightM}, "m",
                       static_cast<int>(plan::kMaxListSize));
      checks::EachReal(sub.add_option("--cross", o->plan.cross_m,
                                      "Cross-track offsets, m (right +; the first is tabulated)")
                           ->delimiter(','),
                       {-plan::kMaxCrossM, plan::kMaxCrossM}, "m",
                       static_cast<int>(plan::kMaxListSize));
      sub.add_option("--csv", o->csv, "Also write every grid cell to this CSV file");
      return [o] {
        if (!o->csv.empty()) {
          files::RefuseOutputsOverInputs({{"--site", o->site}}, {{"--csv", o->csv}});
          files::EnsureWritableDirectory(files::ParentDirectory(o->csv), "--csv");
        }
        const site::Site s = site::LoadSite(o->site);
        o->plan.overrides.focal_mm = o->focal_mm;
        o->plan.overrides.toe_in_deg = o->toe_in_deg;
        const plan::Plan p = plan::MakePlan(s, o->plan);
        fmt::print("{}", plan::FormatPlan(p));
        if (!o->csv.empty()) {
          files::WriteFileAtomically(o->csv, plan::PlanCsv(p));
          fmt::print("\nGrid written to {}\n", o->csv);
        }
        return kExitOk;
      };
    });

}  // namespace
}  // namespace deptrack::app
