// `deptrack report`: plots, tables and an HTML page from analysed departures
// (the folders `deptrack analyze` writes).
#include <fmt/core.h>
#include <fmt/ranges.h>
#include <spdlog/spdlog.h>

#include <filesystem>

#include "app/command.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/report/report.hpp"

namespace deptrack::app {
namespace {

struct Options {
  std::vector<std::string> paths;
  std::string out;
  report::PlotOptions plot;
};

int Run(const Options& o) {
  std::vector<std::string> folders;
  for (const auto& p : o.paths) {
    std::error_code ec;
    if (!std::filesystem::exists(p, ec)) {
      spdlog::error("{}: no such file or folder", p);
      return kExitNoInput;
    }
    const auto found = report::FindDepartureFolders(p);
    if (found.empty()) spdlog::warn("{}: holds no analysed departure (analysis.json)", p);
    folders.insert(folders.end(), found.begin(), found.end());
  }
  if (folders.empty()) {
    spdlog::error("no analysed departure (a folder with analysis.json) in {}",
                  fmt::join(o.paths, ", "));
    return kExitNoInput;
  }
  // One unusable folder does not stop the others; it makes the exit code 65.
  std::vector<report::Departure> departures;
  int bad = 0;
  for (const auto& f : folders) {
    try {
      departures.push_back(report::ReadDeparture(f));
    } catch (const InputError& e) {
      spdlog::error("{}", e.what());
      ++bad;
    }
  }
  if (departures.empty()) return kExitDataErr;
  const auto r = report::WriteReport(departures, {o.out, o.plot});
  fmt::print("{} departures reported ({} files, {} images): {}\n", departures.size(),
             r.files.size(), r.images, r.index_html);
  if (bad > 0) {
    spdlog::error("{} of {} departure folders could not be read (above)", bad, folders.size());
    return kExitDataErr;
  }
  return kExitOk;
}

const bool kRegistered = RegisterCommand(
    "report", "Plots, tables and an HTML page from analysed departures", [](CLI::App& sub) {
      auto o = std::make_shared<Options>();
      sub.add_option("paths", o->paths,
                     "analysed-departure folders (with analysis.json), or folders holding them")
          ->required();
      sub.add_option("--out", o->out, "report folder (created)")->required();
      sub.add_option("--width", o->plot.width_px, "plot width, pixels")
          ->capture_default_str()
          ->check(CLI::Range(320, 8000));
      sub.add_option("--height", o->plot.height_px, "plot height, pixels")
          ->capture_default_str()
          ->check(CLI::Range(240, 8000));
      return [o] { return Run(*o); };
    });

}  // namespace
}  // namespace deptrack::app
