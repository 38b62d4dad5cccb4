#pragma once
// Subcommand registry of the deptrack executable. Each src/app/cmd_*.cpp
// registers itself with a static DEPTRACK_COMMAND(...) so main() needs no
// list of commands and each command is one short file.

#include <CLI/CLI.hpp>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"

namespace deptrack::app {

// Declares the subcommand's options on `sub` and returns the function that
// runs it (after parsing) and returns the process exit code.
using CommandSetup = std::function<std::function<int()>(CLI::App& sub)>;

bool RegisterCommand(const std::string& name, const std::string& description, CommandSetup setup);

// Exit codes (sysexits.h): bad data 65, missing input file 66, bad config 78.
// The README's table of exit codes lists the same.
inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;
inline constexpr int kExitUsage = 2;
inline constexpr int kExitDataErr = 65;
inline constexpr int kExitNoInput = 66;
inline constexpr int kExitConfig = 78;

// Splits an option value of the form NAME=PATH (e.g. --track master=m.csv);
// ConfigError naming the option otherwise.
inline std::pair<std::string, std::string> SplitNamePath(const std::string& spec,
                                                         const std::string& option) {
  const size_t eq = spec.find('=');
  if (eq == std::string::npos || eq == 0 || eq + 1 == spec.size())
    throw ConfigError(option + " '" + spec + "': expected NAME=PATH (e.g. master=master.csv)");
  return {spec.substr(0, eq), spec.substr(eq + 1)};
}

// Adds each path (or the PATH of each NAME=PATH spec when `specs` is true)
// under `role` to `out`, for files::RefuseOutputsOverInputs.
inline void AddPaths(std::vector<files::NamedPath>& out, const std::string& role,
                     const std::vector<std::string>& paths, bool specs = false) {
  for (const std::string& p : paths) {
    if (p.empty()) continue;
    out.push_back({role, specs ? SplitNamePath(p, role).second : p});
  }
}

}  // namespace deptrack::app
