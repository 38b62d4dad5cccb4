#pragma once
// One PLplot plot into one file (private to src/report/).
//
// PLplot keeps its streams in global state and calls exit() on errors it
// cannot report (an output it cannot open, an unknown device). So: every
// session holds one process-wide mutex for its whole life, draws on a
// stream of its own (plmkstrm, ended with plend1, the previous stream made
// current again), and what could make PLplot fail is checked before plinit
// (the device is built in, the file is created beforehand by AtomicFile).
#include <functional>
#include <mutex>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "deptrack/report/report.hpp"

namespace deptrack::report::plot {

// Colour-map-0 indices set by every session (white background).
enum Color : int {
  kBackground = 0,
  kInk = 1,       // axes, text
  kGrid = 2,      // light grey
  kTrack = 3,     // blue
  kBand = 4,      // translucent blue (±3σ)
  kSurface = 5,   // red (obstacle surface)
  kGradient = 6,  // orange (min climb gradient)
  kTurn = 7,      // green (min turn height)
  kRunway = 8,    // dark grey
  kTruth = 9,     // magenta
  kObstacle = 10,
  kArea = 11,        // translucent green (initial climb area)
  kPass = 12,        // green bar
  kFail = 13,        // red bar
  kFirstSeries = 14  // PlotDayProfiles' departures, kSeriesCount of them
};
inline constexpr int kSeriesCount = 10;

// Holds the lock and the stream from construction to destruction.
class Session {
 public:
  // device "pngcairo" or "svgcairo"; `file` must be creatable.
  Session(const std::string& device, const std::string& file, const PlotOptions& options);
  ~Session();
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;

 private:
  std::unique_lock<std::mutex> lock_;
  int previous_stream_ = 0;
};

// Runs `draw` once per format, into <out_dir>/<stem>.png and .svg, each
// written atomically. Throws InputError naming the file when it fails.
PlotFiles RenderBoth(const std::string& out_dir, const std::string& stem,
                     const PlotOptions& options, const std::function<void()>& draw);

// Text for PLplot: its escape character '#' doubled.
std::string Text(std::string_view s);

// One legend entry.
struct LegendEntry {
  std::string text;
  enum Kind { kLine, kSymbol, kBox, kText } kind = kLine;  // kText: text only
  int color = kInk;
  int style = 1;       // pllsty line style
  double width = 2.0;  // line width
  std::string symbol;  // for kSymbol (UTF-8)
};
inline LegendEntry TextEntry(std::string text) {
  LegendEntry e;
  e.text = std::move(text);
  e.kind = LegendEntry::kText;
  return e;
}
// Draws the legend inside the viewport at `position` (PL_POSITION_* bits).
void Legend(const std::vector<LegendEntry>& entries, int position);

}  // namespace deptrack::report::plot
