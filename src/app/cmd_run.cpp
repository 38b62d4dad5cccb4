// `deptrack run --config FILE`: the live service (service/service.hpp);
// `--check-config` loads and checks everything and prints the effective
// configuration instead.
#include <fmt/core.h>

#include "app/command.hpp"
#include "deptrack/service/config.hpp"
#include "deptrack/service/service.hpp"

namespace deptrack::app {
namespace {

struct RunArgs {
  std::string config = "/etc/deptrack/deptrack.toml";
  bool check = false;
};

const bool kRegistered = RegisterCommand(
    "run", "Run the live service: cameras, tracking, departures recorded", [](CLI::App& sub) {
      auto o = std::make_shared<RunArgs>();
      sub.add_option("--config", o->config, "Service configuration (TOML)")->capture_default_str();
      sub.add_flag("--check-config", o->check,
                   "Check the configuration and the files it names, print what is in effect, "
                   "and exit (0 good, 78 bad)");
      return [o] {
        if (o->check) {
          const auto setup = service::LoadServiceSetup(o->config);
          fmt::print("# {}: valid; {} cameras, site {}\n", o->config, setup.config.cameras.size(),
                     setup.site.name);
          fmt::print("{}", setup.config.effective);
          return kExitOk;
        }
        return service::RunService(o->config);
      };
    });

}  // namespace
}  // namespace deptrack::app
