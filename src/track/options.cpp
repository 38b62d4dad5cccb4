// TrackerOptions: Validate and the [tracker] TOML table reader. Messages name
// the file, line and key so that an installer can fix the file without
// reading code (the same style as the site file loader).

#include <fmt/format.h>
#include <toml++/toml.h>

#include <algorithm>
#include <cmath>
#include <string_view>

#include "core/toml_names.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/track/tracker.hpp"

namespace deptrack::track {
namespace {

std::string Where(const std::string& file, const toml::source_region& src) {
  return src.begin.line > 0 ? fmt::format("{}:{}", file, src.begin.line) : file;
}

template <typename E>
using EnumNames = std::initializer_list<std::pair<std::string_view, E>>;

const EnumNames<SearchMode> kSearchNames = {{"window", SearchMode::kWindow},
                                            {"full_frame", SearchMode::kFullFrame}};
const EnumNames<StartRegion> kStartRegionNames = {{"side", StartRegion::kSide},
                                                  {"rect", StartRegion::kRect},
                                                  {"full_frame", StartRegion::kFullFrame}};
const EnumNames<StartSide> kSideNames = {{"left", StartSide::kLeft}, {"right", StartSide::kRight}};
const EnumNames<CentroidMode> kCentroidNames = {{"binary", CentroidMode::kBinary},
                                                {"intensity", CentroidMode::kIntensity}};

// One reader per key type; each knows the field it fills.
class TomlOptionReader {
 public:
  TomlOptionReader(const toml::table& table, std::string file)
      : table_(table), file_(std::move(file)) {}

  void Int(std::string_view key, int& field) {
    Known(key);
    const toml::node* n = table_.get(key);
    if (n == nullptr) return;
    if (!n->is_integer()) WrongType(key, *n, "an integer");
    const std::int64_t v = n->as_integer()->get();
    if (v < -1'000'000'000 || v > 1'000'000'000) {
      Fail(n->source(), fmt::format("key '{}' = {} is out of range", key, v));
    }
    field = static_cast<int>(v);
  }
  // Integers are accepted where a real number is expected (TOML writes 12 for 12.0).
  void Number(std::string_view key, double& field) {
    Known(key);
    const toml::node* n = table_.get(key);
    if (n == nullptr) return;
    if (!n->is_number()) WrongType(key, *n, "a number");
    const double v = n->value<double>().value();
    if (!std::isfinite(v)) Fail(n->source(), fmt::format("key '{}' must be finite", key));
    field = v;
  }
  void Bool(std::string_view key, bool& field) {
    Known(key);
    const toml::node* n = table_.get(key);
    if (n == nullptr) return;
    if (!n->is_boolean()) WrongType(key, *n, "a boolean (true or false)");
    field = n->as_boolean()->get();
  }
  template <typename E>
  void Enum(std::string_view key, E& field, const EnumNames<E>& names) {
    Known(key);
    const toml::node* n = table_.get(key);
    if (n == nullptr) return;
    std::string list;
    for (const auto& [name, value] : names)
      list += (list.empty() ? "\"" : ", \"") + std::string(name) + "\"";
    if (!n->is_string()) WrongType(key, *n, "one of " + list);
    const std::string& s = n->as_string()->get();
    for (const auto& [name, value] : names) {
      if (s == name) {
        field = value;
        return;
      }
    }
    Fail(n->source(), fmt::format("key '{}' = \"{}\" is not one of {}", key, s, list));
  }

  // After every key was read: anything else in the table is unknown.
  void RejectUnknown() const {
    for (auto&& [key, node] : table_) {
      if (std::find(known_.begin(), known_.end(), key.str()) == known_.end()) {
        std::string list;
        for (auto k : known_) list += (list.empty() ? "" : ", ") + std::string(k);
        Fail(key.source(), fmt::format("unknown key '{}' (known keys: {})", key.str(), list));
      }
    }
  }
  [[noreturn]] void Fail(const toml::source_region& src, const std::string& message) const {
    throw ConfigError(fmt::format("{}: [tracker]: {}", Where(file_, src), message));
  }
  const toml::source_region& source() const { return table_.source(); }

 private:
  void Known(std::string_view key) { known_.push_back(key); }
  [[noreturn]] void WrongType(std::string_view key, const toml::node& n,
                              const std::string& expected) const {
    Fail(n.source(), fmt::format("key '{}' must be {}, not {}", key, expected, TomlTypeName(n)));
  }

  const toml::table& table_;
  std::string file_;
  std::vector<std::string_view> known_;
};

bool Finite(double v) { return std::isfinite(v); }

}  // namespace

std::string TrackerOptions::Validate() const {
  // Each check names the key a person would change.
  if (frame_gap < 1) return fmt::format("frame_gap = {} must be at least 1", frame_gap);
  if (frame_gap_max < frame_gap || frame_gap_max > 1000) {
    return fmt::format("frame_gap_max = {} must be in [frame_gap = {}, 1000]", frame_gap_max,
                       frame_gap);
  }
  if (!Finite(gap_min_separation_px) || gap_min_separation_px <= 0) {
    return "gap_min_separation_px must be positive";
  }
  if (!Finite(gap_max_separation_px) || gap_max_separation_px <= gap_min_separation_px) {
    return fmt::format("gap_max_separation_px = {} must exceed gap_min_separation_px = {}",
                       gap_max_separation_px, gap_min_separation_px);
  }
  if (diff_low_gray < 1 || diff_low_gray > 255) {
    return fmt::format("diff_low_gray = {} must be in [1, 255]", diff_low_gray);
  }
  if (diff_high_gray < diff_low_gray || diff_high_gray > 255) {
    return fmt::format("diff_high_gray = {} must be in [diff_low_gray = {}, 255]", diff_high_gray,
                       diff_low_gray);
  }
  // Even kernels have no centre pixel: open and close would shift the blob
  // by half a pixel and bias the centroid.
  if (open_kernel_px < 1 || open_kernel_px > 31 || open_kernel_px % 2 == 0) {
    return fmt::format("open_kernel_px = {} must be odd, 1 to 31", open_kernel_px);
  }
  if (close_kernel_px < 1 || close_kernel_px > 31 || close_kernel_px % 2 == 0) {
    return fmt::format("close_kernel_px = {} must be odd, 1 to 31", close_kernel_px);
  }
  if (start_side_width_px < 1) return "start_side_width_px must be at least 1";
  if (start_row_top_px < 0 || start_row_bottom_px <= start_row_top_px) {
    return fmt::format(
        "start_row_top_px = {} and start_row_bottom_px = {} must satisfy 0 <= top < bottom",
        start_row_top_px, start_row_bottom_px);
  }
  if (start_rect_x_px < 0 || start_rect_y_px < 0 || start_rect_width_px < 1 ||
      start_rect_height_px < 1) {
    return "start_rect_x_px, start_rect_y_px must be >= 0 and start_rect_width_px, "
           "start_rect_height_px >= 1";
  }
  if (!Finite(window_margin_px) || window_margin_px < 0) return "window_margin_px must be >= 0";
  if (!Finite(window_sigma) || window_sigma < 0) return "window_sigma must be >= 0";
  if (!Finite(window_coast_growth_px) || window_coast_growth_px < 0) {
    return "window_coast_growth_px must be >= 0";
  }
  if (!Finite(max_area_px) || max_area_px <= 0) return "max_area_px must be positive";
  if (!Finite(acquire_min_area_px) || acquire_min_area_px <= 0 ||
      acquire_min_area_px > max_area_px) {
    return fmt::format("acquire_min_area_px = {} must be in (0, max_area_px = {}]",
                       acquire_min_area_px, max_area_px);
  }
  if (!Finite(track_min_area_px) || track_min_area_px <= 0 || track_min_area_px > max_area_px) {
    return fmt::format("track_min_area_px = {} must be in (0, max_area_px = {}]", track_min_area_px,
                       max_area_px);
  }
  if (!Finite(merge_gap_px) || merge_gap_px < 0) return "merge_gap_px must be >= 0";
  if (!Finite(lobe_pair_max_px) || lobe_pair_max_px < 0) return "lobe_pair_max_px must be >= 0";
  if (!Finite(gate_chi2) || gate_chi2 <= 0) return "gate_chi2 must be positive";
  if (!Finite(max_lobe_imbalance) || max_lobe_imbalance <= 0 || max_lobe_imbalance > 1) {
    return "max_lobe_imbalance must be in (0, 1]";
  }
  if (!Finite(max_area_ratio) || max_area_ratio <= 1) return "max_area_ratio must exceed 1";
  if (!Finite(silhouette_sigma) || silhouette_sigma <= 0) return "silhouette_sigma must be > 0";
  if (silhouette_margin_px < 2) return "silhouette_margin_px must be >= 2";
  if (!Finite(silhouette_min_area_px) || silhouette_min_area_px < 0)
    return "silhouette_min_area_px must be >= 0";
  if (!Finite(accel_noise_px_s2) || accel_noise_px_s2 <= 0) {
    return "accel_noise_px_s2 must be positive";
  }
  if (!Finite(measurement_noise_px) || measurement_noise_px <= 0) {
    return "measurement_noise_px must be positive";
  }
  if (confirm_hits < 2) return fmt::format("confirm_hits = {} must be at least 2", confirm_hits);
  if (confirm_window < confirm_hits || confirm_window > 32) {
    return fmt::format("confirm_window = {} must be in [confirm_hits = {}, 32]", confirm_window,
                       confirm_hits);
  }
  if (!Finite(max_speed_px_per_frame) || max_speed_px_per_frame <= 0) {
    return "max_speed_px_per_frame must be positive";
  }
  if (!Finite(min_speed_px_per_frame) || min_speed_px_per_frame < 0 ||
      min_speed_px_per_frame >= max_speed_px_per_frame) {
    return fmt::format("min_speed_px_per_frame = {} must be in [0, max_speed_px_per_frame = {})",
                       min_speed_px_per_frame, max_speed_px_per_frame);
  }
  if (!Finite(max_vertical_ratio) || max_vertical_ratio <= 0) {
    return "max_vertical_ratio must be positive";
  }
  if (max_coast_frames < 0) return "max_coast_frames must be >= 0";
  if (!Finite(end_area_px) || end_area_px < 0) return "end_area_px must be >= 0";
  if (end_frames < 1) return "end_frames must be at least 1";
  if (max_tentatives < 1) return "max_tentatives must be at least 1";
  if (illumination_grid_step_px < 1) return "illumination_grid_step_px must be at least 1";
  if (!Finite(illumination_jump_gray) || illumination_jump_gray <= 0) {
    return "illumination_jump_gray must be positive";
  }
  if (!Finite(max_changed_fraction) || max_changed_fraction <= 0 || max_changed_fraction > 1) {
    return "max_changed_fraction must be in (0, 1]";
  }
  return "";
}

TrackerOptions TrackerOptionsFromToml(const toml::table& table, const std::string& where) {
  TrackerOptions o;
  TomlOptionReader r(table, where);
  r.Int("frame_gap", o.frame_gap);
  r.Bool("adaptive_gap", o.adaptive_gap);
  r.Int("frame_gap_max", o.frame_gap_max);
  r.Number("gap_min_separation_px", o.gap_min_separation_px);
  r.Number("gap_max_separation_px", o.gap_max_separation_px);
  r.Int("diff_low_gray", o.diff_low_gray);
  r.Int("diff_high_gray", o.diff_high_gray);
  r.Bool("open", o.open);
  r.Int("open_kernel_px", o.open_kernel_px);
  r.Bool("close", o.close);
  r.Int("close_kernel_px", o.close_kernel_px);
  r.Enum("search", o.search, kSearchNames);
  r.Enum("start_region", o.start_region, kStartRegionNames);
  r.Enum("start_side", o.start_side, kSideNames);
  r.Int("start_side_width_px", o.start_side_width_px);
  r.Int("start_row_top_px", o.start_row_top_px);
  r.Int("start_row_bottom_px", o.start_row_bottom_px);
  r.Int("start_rect_x_px", o.start_rect_x_px);
  r.Int("start_rect_y_px", o.start_rect_y_px);
  r.Int("start_rect_width_px", o.start_rect_width_px);
  r.Int("start_rect_height_px", o.start_rect_height_px);
  r.Number("window_margin_px", o.window_margin_px);
  r.Number("window_sigma", o.window_sigma);
  r.Number("window_coast_growth_px", o.window_coast_growth_px);
  r.Number("acquire_min_area_px", o.acquire_min_area_px);
  r.Number("track_min_area_px", o.track_min_area_px);
  r.Number("max_area_px", o.max_area_px);
  r.Number("merge_gap_px", o.merge_gap_px);
  r.Number("lobe_pair_max_px", o.lobe_pair_max_px);
  r.Number("gate_chi2", o.gate_chi2);
  r.Enum("centroid", o.centroid, kCentroidNames);
  r.Number("max_lobe_imbalance", o.max_lobe_imbalance);
  r.Number("max_area_ratio", o.max_area_ratio);
  r.Bool("silhouette", o.silhouette);
  r.Number("silhouette_sigma", o.silhouette_sigma);
  r.Int("silhouette_margin_px", o.silhouette_margin_px);
  r.Number("silhouette_min_area_px", o.silhouette_min_area_px);
  r.Number("accel_noise_px_s2", o.accel_noise_px_s2);
  r.Number("measurement_noise_px", o.measurement_noise_px);
  r.Int("confirm_hits", o.confirm_hits);
  r.Int("confirm_window", o.confirm_window);
  r.Number("max_speed_px_per_frame", o.max_speed_px_per_frame);
  r.Number("min_speed_px_per_frame", o.min_speed_px_per_frame);
  r.Number("max_vertical_ratio", o.max_vertical_ratio);
  r.Int("max_coast_frames", o.max_coast_frames);
  r.Number("end_area_px", o.end_area_px);
  r.Int("end_frames", o.end_frames);
  r.Int("max_tentatives", o.max_tentatives);
  r.Int("illumination_grid_step_px", o.illumination_grid_step_px);
  r.Number("illumination_jump_gray", o.illumination_jump_gray);
  r.Bool("illumination_compensation", o.illumination_compensation);
  r.Number("max_changed_fraction", o.max_changed_fraction);
  r.RejectUnknown();
  if (const std::string problem = o.Validate(); !problem.empty()) r.Fail(r.source(), problem);
  return o;
}

TrackerOptions LoadTrackerOptions(const std::string& path) {
  toml::table doc;
  try {
    doc = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    const auto& b = e.source().begin;
    throw ConfigError(
        fmt::format("{}:{}:{}: TOML syntax error: {}", path, b.line, b.column, e.description()));
  }
  const auto* table = doc["tracker"].as_table();
  if (!table) throw ConfigError(path + ": no [tracker] table");
  return TrackerOptionsFromToml(*table, path);
}

}  // namespace deptrack::track
