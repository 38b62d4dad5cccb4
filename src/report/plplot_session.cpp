// PLplot sessions: the lock, the stream, the palette, atomic output files.
#include "report/plplot_session.hpp"

#include <fmt/core.h>
#include <plplot.h>

#include <filesystem>

#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"

namespace deptrack::report::plot {
namespace {

std::mutex& PlplotMutex() {
  static std::mutex m;
  return m;
}

// Whether PLplot was built with `device` (plgDevs lists them).
bool HasDevice(const std::string& device) {
  static const std::vector<std::string> devices = [] {
    std::vector<const char*> menu(256), names(256);
    int n = static_cast<int>(names.size());
    const char** pm = menu.data();
    const char** pn = names.data();
    plgDevs(&pm, &pn, &n);
    return std::vector<std::string>(names.begin(), names.begin() + n);
  }();
  for (const auto& d : devices)
    if (d == device) return true;
  return false;
}

struct Rgba {
  int r, g, b;
  double a;
};
// Index order as in enum Color. Series colours: Tableau 10.
constexpr Rgba kPalette[] = {
    {255, 255, 255, 1.0},
    {20, 20, 20, 1.0},
    {215, 215, 215, 1.0},
    {31, 90, 180, 1.0},
    {31, 119, 180, 0.22},
    {200, 30, 30, 1.0},
    {240, 140, 0, 1.0},
    {30, 150, 60, 1.0},
    {90, 90, 90, 1.0},
    {200, 0, 160, 1.0},
    {120, 70, 20, 1.0},
    {60, 170, 80, 0.15},
    {70, 170, 90, 1.0},
    {215, 60, 50, 1.0},
    // series
    {31, 119, 180, 1.0},
    {255, 127, 14, 1.0},
    {44, 160, 44, 1.0},
    {214, 39, 40, 1.0},
    {148, 103, 189, 1.0},
    {140, 86, 75, 1.0},
    {227, 119, 194, 1.0},
    {127, 127, 127, 1.0},
    {188, 189, 34, 1.0},
    {23, 190, 207, 1.0},
};
static_assert(std::size(kPalette) == kFirstSeries + kSeriesCount);

}  // namespace

Session::Session(const std::string& device, const std::string& file, const PlotOptions& options)
    : lock_(PlplotMutex()) {
  if (!HasDevice(device))
    throw InputError(fmt::format("{}: this PLplot has no '{}' device (install plplot-driver-cairo)",
                                 file, device));
  PLINT previous = 0;
  plgstrm(&previous);
  previous_stream_ = previous;
  PLINT stream = 0;
  plmkstrm(&stream);  // a fresh stream, now current
  plsdev(device.c_str());
  plsfnam(file.c_str());
  plspage(0, 0, options.width_px, options.height_px, 0, 0);
  plscmap0n(static_cast<PLINT>(std::size(kPalette)));
  for (std::size_t i = 0; i < std::size(kPalette); ++i)
    plscol0a(static_cast<PLINT>(i), kPalette[i].r, kPalette[i].g, kPalette[i].b, kPalette[i].a);
  plscolbg(255, 255, 255);
  plinit();
  plfontld(1);
  plschr(0, 1.05);
  // Plain tick labels (-5000, 0.005), never a separate "x10^3" on the edge.
  plsxax(12, 0);
  plsyax(12, 0);
  pladv(0);
}

Session::~Session() {
  plend1();  // ends and frees the current (our) stream
  plsstrm(previous_stream_);
}

PlotFiles RenderBoth(const std::string& out_dir, const std::string& stem,
                     const PlotOptions& options, const std::function<void()>& draw) {
  files::EnsureWritableDirectory(out_dir, "report output folder");
  PlotFiles out;
  out.png = (std::filesystem::path(out_dir) / (stem + ".png")).string();
  out.svg = (std::filesystem::path(out_dir) / (stem + ".svg")).string();
  for (const auto& [device, path] : {std::pair<std::string, std::string>{"pngcairo", out.png},
                                     std::pair<std::string, std::string>{"svgcairo", out.svg}}) {
    files::AtomicFile f(path);
    {
      Session s(device, f.temp_path(), options);
      draw();
    }
    std::error_code ec;
    if (std::filesystem::file_size(f.temp_path(), ec) == 0 || ec)
      throw InputError(fmt::format("{}: PLplot ({}) wrote nothing", path, device));
    f.Commit();
  }
  return out;
}

std::string Text(std::string_view s) {
  std::string out;
  for (const char c : s) {
    out += c;
    if (c == '#') out += '#';
  }
  return out;
}

void Legend(const std::vector<LegendEntry>& entries, int position) {
  if (entries.empty()) return;
  const int n = static_cast<int>(entries.size());
  std::vector<PLINT> opt(n), text_colors(n), box_colors(n), box_patterns(n), line_colors(n),
      line_styles(n), symbol_colors(n), symbol_numbers(n);
  std::vector<PLFLT> box_scales(n), box_widths(n), line_widths(n), symbol_scales(n);
  std::vector<std::string> texts(n), symbols(n);
  std::vector<const char*> text_ptrs(n), symbol_ptrs(n);
  for (int i = 0; i < n; ++i) {
    const LegendEntry& e = entries[i];
    opt[i] = e.kind == LegendEntry::kLine     ? PL_LEGEND_LINE
             : e.kind == LegendEntry::kSymbol ? PL_LEGEND_SYMBOL
             : e.kind == LegendEntry::kBox    ? PL_LEGEND_COLOR_BOX
                                              : PL_LEGEND_NONE;
    text_colors[i] = kInk;
    box_colors[i] = line_colors[i] = symbol_colors[i] = e.color;
    box_patterns[i] = 0;
    box_scales[i] = 0.8;
    box_widths[i] = 1.0;
    line_styles[i] = e.style;
    line_widths[i] = e.width;
    symbol_scales[i] = 1.0;
    symbol_numbers[i] = 1;
    texts[i] = Text(e.text);
    symbols[i] = e.symbol.empty() ? "•" : e.symbol;
  }
  for (int i = 0; i < n; ++i) {
    text_ptrs[i] = texts[i].c_str();
    symbol_ptrs[i] = symbols[i].c_str();
  }
  PLFLT width = 0, height = 0;
  pllegend(&width, &height, PL_LEGEND_BACKGROUND | PL_LEGEND_BOUNDING_BOX, position, 0.015, 0.02,
           0.06, kBackground, kInk, 1, 0, 0, n, opt.data(), 0.8, 0.85, 1.6, 0.0, text_colors.data(),
           text_ptrs.data(), box_colors.data(), box_patterns.data(), box_scales.data(),
           box_widths.data(), line_colors.data(), line_styles.data(), line_widths.data(),
           symbol_colors.data(), symbol_scales.data(), symbol_numbers.data(), symbol_ptrs.data());
}

}  // namespace deptrack::report::plot
