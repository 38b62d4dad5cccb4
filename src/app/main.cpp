// deptrack: parses the command line and dispatches to a subcommand. Errors
// that reach here are reported in one line and mapped to an exit code.

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/sinks/systemd_sink.h>
#include <spdlog/spdlog.h>

#include <cstdlib>
#include <iostream>
#include <map>
#include <memory>
#include <vector>

#include "app/command.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/core/logging.hpp"

namespace deptrack::app {
namespace {
struct Entry {
  std::string description;
  CommandSetup setup;
};
std::map<std::string, Entry>& Registry() {
  static std::map<std::string, Entry> registry;
  return registry;
}
}  // namespace

// One line for a command-line error, naming the offending word: an unknown
// command, an unknown option, or an option whose value is refused.
std::string UsageMessage(const CLI::ParseError& e, int argc, char** argv) {
  std::string first;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--log-level") {
      ++i;
      continue;
    }
    if (arg.rfind("--log-level=", 0) == 0) continue;
    first = arg;
    break;
  }
  if (!first.empty() && first[0] != '-' && Registry().count(first) == 0) {
    std::string names;
    for (const auto& [name, entry] : Registry()) names += (names.empty() ? "" : ", ") + name;
    return "unknown command '" + first + "' (commands: " + names + ")";
  }
  std::string what = e.what();
  if (what.empty()) what = e.get_name();
  return "usage error: " + what + " (see 'deptrack " +
         (first.empty() || first[0] == '-' ? std::string() : first + " ") + "--help')";
}

bool RegisterCommand(const std::string& name, const std::string& description, CommandSetup setup) {
  Registry()[name] = Entry{description, std::move(setup)};
  return true;
}
}  // namespace deptrack::app

int main(int argc, char** argv) {
  using namespace deptrack::app;
  deptrack::InitLogging(argv[0]);
  CLI::App app{"deptrack " DEPTRACK_VERSION
               ": 3-D tracking of departing aircraft with fixed runway cameras"};
  app.require_subcommand(1);
  app.set_version_flag("--version", DEPTRACK_VERSION);
  std::string log_level = "info";
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error, off")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}));

  std::vector<std::pair<CLI::App*, std::function<int()>>> runners;
  for (auto& [name, entry] : Registry()) {
    CLI::App* sub = app.add_subcommand(name, entry.description);
    runners.emplace_back(sub, entry.setup(*sub));
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help and --version are "errors" with exit code 0: CLI11 prints them.
    if (e.get_exit_code() == 0) return app.exit(e);
    std::cerr << "deptrack: " << UsageMessage(e, argc, argv) << "\n";
    return kExitUsage;
  }
  // Logs go to stderr so that stdout carries only the command's output.
  // Under systemd (its journal is our stderr) messages go to the journal
  // with their priority; Ceres's glog output with them (InitLogging).
  if (std::getenv("JOURNAL_STREAM") != nullptr) {
    spdlog::set_default_logger(spdlog::systemd_logger_mt("deptrack", "deptrack"));
    spdlog::set_pattern("%v");
  } else {
    spdlog::set_default_logger(spdlog::stderr_color_mt("deptrack"));
    spdlog::set_pattern("%^%l%$: %v");
  }
  spdlog::set_level(spdlog::level::from_str(log_level));
  for (auto& [sub, run] : runners) {
    if (!sub->parsed()) continue;
    try {
      return run();
    } catch (const deptrack::ConfigError& e) {
      spdlog::error("{}", e.what());
      return kExitConfig;
    } catch (const deptrack::InputError& e) {
      spdlog::error("{}", e.what());
      return kExitDataErr;
    } catch (const std::exception& e) {
      spdlog::error("{}", e.what());
      return kExitFailure;
    } catch (...) {
      spdlog::error("{}: failed with an unknown error", sub->get_name());
      return kExitFailure;
    }
  }
  return kExitFailure;
}
