// `deptrack run --config FILE`: the live service (service/service.hpp);
// `--check-config` loads and checks everything and prints the effective
// configuration instead.
#include <fmt/core.h>

#include "app/command.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/core/time.hpp"
#include "deptrack/service/config.hpp"
#include "deptrack/service/service.hpp"

namespace deptrack::app {
namespace {

struct RunArgs {
  std::string config = "/etc/deptrack/deptrack.toml";
  bool check = false;
  std::string clock_start;  // empty: the real clock
  double clock_rate = 1.0;
};

const bool kRegistered = RegisterCommand(
    "run", "Run the live service: cameras, tracking, departures recorded", [](CLI::App& sub) {
      auto o = std::make_shared<RunArgs>();
      sub.add_option("--config", o->config, "Service configuration (TOML)")->capture_default_str();
      sub.add_flag("--check-config", o->check,
                   "Check the configuration and the files it names, print what is in effect, "
                   "and exit (0 good, 78 bad)");
      sub.add_option("--clock-start", o->clock_start,
                     "For tests and demonstrations: run the operating hours and the day's count "
                     "on a simulated clock from this UTC instant (YYYY-MM-DDTHH:MM:SSZ); the "
                     "cameras' stamps stay their own");
      sub.add_option("--clock-rate", o->clock_rate,
                     "How many times as fast the simulated clock runs (with --clock-start)")
          ->capture_default_str();
      return [o] {
        if (o->check) {
          const auto setup = service::LoadServiceSetup(o->config);
          fmt::print("# {}: valid; {} cameras, site {}\n", o->config, setup.config.cameras.size(),
                     setup.site.name);
          fmt::print("{}", setup.config.effective);
          return kExitOk;
        }
        if (o->clock_start.empty()) return service::RunService(o->config);
        const auto start = ParseUtc(o->clock_start);
        if (!start || start->base != TimeBase::kUnixEpoch)
          throw ConfigError(
              fmt::format("--clock-start \"{}\" is not a UTC date and time (YYYY-MM-DDTHH:MM:SSZ)",
                          o->clock_start));
        return service::RunService(o->config,
                                   service::ServiceClock::Simulated(start->t, o->clock_rate));
      };
    });

}  // namespace
}  // namespace deptrack::app
